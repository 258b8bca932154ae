// BVH files (what `stream` and `generate` write and `motion check-bvh` reads back).
#include "src/export/bvh.h"
#include "tests/fuzz/fuzz_input.h"

MS_FUZZ_TARGET(bvh) {
  const auto file = ms::fuzz::as_file(data, size, "motion.bvh");
  return ms::fuzz::refused_cleanly([&] { ms::exporter::read_bvh(file); });
}
