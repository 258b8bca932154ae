// HumanML3D texts/<id>.txt lines: "caption#word/POS ...#start#end".
#include "src/data/humanml3d.h"
#include "tests/fuzz/fuzz_input.h"

MS_FUZZ_TARGET(caption_line) {
  ms::data::DataProblems problems;
  ms::fuzz::for_each_line(data, size, [&](const std::string& line, int number) {
    ms::fuzz::refused_cleanly([&] { ms::data::parse_caption_line(line, "fuzz.txt", number, problems); });
  });
  return 0;
}
