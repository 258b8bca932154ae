// NumPy .npy bytes (HumanML3D's new_joint_vecs, AMASS members, FlowMDM's files).
#include "src/util/npy.h"
#include "tests/fuzz/fuzz_input.h"

MS_FUZZ_TARGET(npy) {
  const std::string bytes = ms::fuzz::as_bytes(data, size);
  ms::fuzz::refused_cleanly([&] { ms::parse_npy<float>(bytes, "fuzz.npy"); });
  ms::fuzz::refused_cleanly([&] { ms::parse_npy<int64_t>(bytes, "fuzz.npy"); });
  return ms::fuzz::refused_cleanly([&] { ms::parse_npy_string(bytes, "fuzz.npy"); });
}
