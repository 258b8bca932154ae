// A small real HumanML3D folder built in a scratch directory from the sample data: clips
// 012314 (train, 170 frames, float32) and 000000 (test, 116 frames, float64) with
// their real captions, the official Mean/Std and an empty val split. 012314.txt gets
// three extra sub-clip captions (HumanML3D's own sub-clip lines are not available
// here) so crops are exercised.
#pragma once
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tests/test_support.h"

namespace ms::test {

// Lines appended to 012314.txt: crops [20, 90), [100, 170) (end clamped from 198)
// and [40, 70) (30 frames: below min_frames).
inline const char* kExtraSubClipCaptions =
    "the person serves the ball.#the/DET person/NOUN serve/VERB the/DET ball/NOUN#1.03#4.5\n"
    "then walks to the side.#then/ADV walk/VERB to/ADP the/DET side/NOUN#5.0#9.9\n"
    "a short step.#a/DET short/ADJ step/NOUN#2.0#3.5\n";

// Fails the test when the file cannot be written: a test that damages a copied file must
// not go on with the undamaged one.
inline void write_text(const std::filesystem::path& path, const std::string& text) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary);
  out << text;
  out.close();
  if (!out) ADD_FAILURE() << "cannot write " << path;
}

inline std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The sample-data files write_real_sample_folder copies: a test calling it starts with
// MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles).
inline const std::vector<std::string> kRealSampleFolderFiles = {
    "humanml3d/HumanML3D/new_joint_vecs/012314.npy", "humanml3d_ericguoict/HumanML3D/new_joint_vecs/000000.npy",
    "humanml3d_ericguoict/HumanML3D/texts/000000.txt", "transcribed/humanml3d_texts/012314.txt",
    "humanml3d/HumanML3D/Mean.npy",                  "humanml3d/HumanML3D/Std.npy"};

inline void write_real_sample_folder(const std::filesystem::path& root) {
  namespace fs = std::filesystem;
  const fs::path data = sample_data_dir();
  // The copies are the tests' to change: writable, though the sample files may be
  // read-only (which only root could ignore).
  const auto copy = [&](const std::string& from, const std::string& to) {
    fs::copy_file(data / from, root / to);
    fs::permissions(root / to, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::add);
  };
  fs::create_directories(root / "new_joint_vecs");
  fs::create_directories(root / "texts");
  copy("humanml3d/HumanML3D/new_joint_vecs/012314.npy", "new_joint_vecs/012314.npy");
  copy("humanml3d_ericguoict/HumanML3D/new_joint_vecs/000000.npy", "new_joint_vecs/000000.npy");
  copy("humanml3d_ericguoict/HumanML3D/texts/000000.txt", "texts/000000.txt");
  write_text(root / "texts/012314.txt",
             read_text(data / "transcribed/humanml3d_texts/012314.txt") + kExtraSubClipCaptions);
  copy("humanml3d/HumanML3D/Mean.npy", "Mean.npy");
  copy("humanml3d/HumanML3D/Std.npy", "Std.npy");
  write_text(root / "train.txt", "012314\n");
  write_text(root / "val.txt", "");
  write_text(root / "test.txt", "000000\n");
}

}  // namespace ms::test
