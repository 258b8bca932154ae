// motionstream checkpoint seal: checkpoints written before they carried a checksum trailer
// are refused by every reader (src/runtime/checkpoint.h says why); this checks each one in
// a child process and adds the trailer.
#include <iostream>

#include "src/cli/command.h"
#include "src/runtime/checkpoint.h"
#include "src/util/error.h"

namespace ms::cli {
namespace {

int run_seal(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Check that checkpoints without a checksum trailer load (in a child process, so a "
                           "damaged one cannot crash this one) and add the trailer. Every file is reported; the "
                           "exit code is 1 if any could not be sealed.");
  options.add_options()("files", "Checkpoint files (.pt)", cxxopts::value<std::vector<std::string>>());
  options.parse_positional({"files"});
  options.positional_help("FILE.pt...");
  const auto args = parse_or_throw(options, argc, argv);
  if (!args.count("files")) throw UsageError("checkpoint seal: name at least one checkpoint file");
  const auto files = args["files"].as<std::vector<std::string>>();
  size_t failed = 0;
  for (const auto& file : files) {
    try {
      const bool sealed = runtime::seal_checkpoint(file);
      std::cout << file << (sealed ? ": sealed\n" : ": already has a checksum trailer (verified)\n");
    } catch (const DataError& e) {
      std::cout.flush();
      std::cerr << e.what() << "\n";
      ++failed;
    }
  }
  if (!failed) return 0;
  std::cerr << "checkpoint seal: " << failed << " of " << files.size()
            << " file(s) could not be sealed; each was left as it was\n";
  return 1;
}

const CommandRegistration registration("checkpoint seal",
                                       "Add the checksum trailer to checkpoints from before it existed", run_seal);

}  // namespace
}  // namespace ms::cli
