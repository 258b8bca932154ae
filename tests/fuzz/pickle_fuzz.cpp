// Python pickles: the T2M GloVe vocabulary (plain data) and the data.pkl of torch.save
// archives (CLIP, finest.tar); the first byte picks which reader.
#include "eval/python_pickle.h"
#include "tests/fuzz/fuzz_input.h"

MS_FUZZ_TARGET(pickle) {
  if (size == 0) return 0;
  const auto kind = data[0] & 1 ? ms::eval::PickleKind::kTorchSave : ms::eval::PickleKind::kPlainData;
  const std::string bytes = ms::fuzz::as_bytes(data + 1, size - 1);
  return ms::fuzz::refused_cleanly([&] { ms::eval::parse_pickle(bytes, "fuzz.pkl", kind); });
}
