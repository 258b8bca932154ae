#include "src/util/ports.h"

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include "src/util/error.h"

namespace ms {

int free_local_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw DataError("cannot open a socket to find a free port on 127.0.0.1");
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof address;
  const bool found = ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0 &&
                     ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0;
  ::close(fd);
  if (!found) throw DataError("cannot find a free port on 127.0.0.1");
  return ntohs(address.sin_port);
}

}  // namespace ms
