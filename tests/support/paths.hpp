#pragma once
// Where tests find the project's files and the shared reference data.

#include <filesystem>

namespace comand::test {

// Root of the source tree (config/, tests/data/ live here).
std::filesystem::path source_dir();
// tests/data/reference: a verbatim copy of the public COMAN URDF with its BSD licence.
std::filesystem::path reference_dir();
// The build tree (build/bin holds the programs).
std::filesystem::path binary_dir();

}  // namespace comand::test

// Fails the current test with a message when a path it needs is absent (a test never skips
// silently because a file is missing).
#define COMAND_REQUIRE_PATH(path)                                                   \
  do {                                                                              \
    ASSERT_TRUE(std::filesystem::exists(path)) << "missing: " << (path);            \
  } while (false)
