// `bench data`'s measurement: loading a HumanML3D-sized random folder against its packed
// HDF5 file (`data pack`), with a warm and a cold page cache.
#pragma once
#include <nlohmann/json.hpp>

#include "src/data/random_humanml3d.h"

namespace ms::bench {

// Writes a random folder of `spec` to a scratch directory (removed after), packs it, checks
// that the packed file loads the same dataset, and times each load: cold first (the files
// evicted from the page cache), then warm. It sets this process's malloc to keep freed
// memory, so that the timings do not measure first-touch page faults. Returns the JSON
// `bench data` saves.
nlohmann::json benchmark_data_loading(const data::RandomFolderSpec& spec);

}  // namespace ms::bench
