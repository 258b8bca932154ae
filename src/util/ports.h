// A local TCP port for a rendezvous (the launcher's TCP store, tests of several ranks).
#pragma once

namespace ms {

// A TCP port on 127.0.0.1 that no one listens on now: the kernel's choice for port 0.
// DataError when the kernel gives none.
int free_local_port();

}  // namespace ms
