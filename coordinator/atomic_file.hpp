// Files replaced whole: a reader (or a crash at any moment) sees the old file or the new one.
#pragma once

#include <filesystem>
#include <string>

namespace coord {

// The bytes go to path.tmp, are flushed to the disk, and the temporary file is renamed over path
// (rename is atomic), then the directory entry is flushed too. Throws OutputError, removing the
// temporary file. With `stall_hook` (checkpoints), LBMDEM_TEST_CHECKPOINT_STALL_MS (a test hook)
// pauses half-way through the write, so that a test can kill the process there.
void write_atomically(const std::filesystem::path& path, const std::string& bytes, bool stall_hook = false);

}  // namespace coord
