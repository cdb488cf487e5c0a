#include "atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>

#include "output.hpp"

namespace coord {

void write_atomically(const std::filesystem::path& path, const std::string& bytes, bool stall_hook) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw OutputError(tmp.string() + ": cannot create: " + std::strerror(errno));
  const char* stall = stall_hook ? std::getenv("LBMDEM_TEST_CHECKPOINT_STALL_MS") : nullptr;
  std::size_t done = 0;
  bool stalled = false;
  while (done < bytes.size()) {
    std::size_t chunk = bytes.size() - done;
    if (stall && !stalled) chunk = std::max<std::size_t>(1, bytes.size() / 2);
    const ssize_t w = ::write(fd, bytes.data() + done, chunk);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      throw OutputError(tmp.string() + ": write failed: " + why);
    }
    done += std::size_t(w);
    if (stall && !stalled) {
      stalled = true;
      ::usleep(useconds_t(std::atol(stall)) * 1000);
    }
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw OutputError(tmp.string() + ": cannot flush to disk: " + why);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw OutputError(path.string() + ": cannot replace with " + tmp.string() + ": " + why);
  }
  const int dir =
      ::open(path.parent_path().empty() ? "." : path.parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
}

}  // namespace coord
