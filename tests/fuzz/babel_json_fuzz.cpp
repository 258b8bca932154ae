// BABEL annotation JSON (train.json, val.json): the sources, every sequence's labels and,
// for sid 1 (which has a 90-frame feature file), its segments.
#include <vector>

#include "src/data/babel.h"
#include "src/util/npy.h"
#include "tests/fuzz/fuzz_input.h"

MS_FUZZ_TARGET(babel_json) {
  const auto file = ms::fuzz::as_file(data, size, "babel.json");
  ms::data::BabelOptions options;
  options.features_dir = file.parent_path() / "features";
  static const bool written = [&] {
    const std::vector<float> features(90 * 263, 0.5f);
    ms::write_npy(options.features_dir / "1.npy", {90, 263}, features.data());
    return true;
  }();
  (void)written;
  ms::fuzz::refused_cleanly([&] { ms::data::read_babel_sources(file); });
  return ms::fuzz::refused_cleanly([&] { ms::data::load_babel(file, options); });
}
