#include "tests/support/paths.hpp"

namespace comand::test {

std::filesystem::path source_dir() { return COMAND_SOURCE_DIR; }
// The verbatim copy in tests/data/reference (tests/data/reference/README.md), so that tests using
// it never depend on a directory outside the checkout.
std::filesystem::path reference_dir() { return source_dir() / "tests" / "data" / "reference"; }
std::filesystem::path binary_dir() { return COMAND_BINARY_DIR; }

}  // namespace comand::test
