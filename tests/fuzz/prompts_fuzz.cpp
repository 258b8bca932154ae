// Instruction lines of `stream --prompts` and `generate --prompts`: "text" or "text | seconds".
#include "src/stream/motion_stream.h"
#include "tests/fuzz/fuzz_input.h"

MS_FUZZ_TARGET(prompts) {
  ms::fuzz::for_each_line(data, size, [](const std::string& line, int number) {
    ms::fuzz::refused_cleanly([&] { ms::stream::parse_instruction(line, "fuzz:" + std::to_string(number)); });
  });
  return 0;
}
