// Helpers of the integration tests that run the coordinator binary as a child process and read
// its run directory.
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <hdf5.h>
#include <signal.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace it {

namespace fs = std::filesystem;

// A small adhesive suspension in a periodic duct (without time and output blocks): a pair that
// bonds at once (gap 10 nm, closing at 5 cm/s), a particle on the floor (wall contact, adhesive)
// and a free one, so that a run carries pair and wall springs, JKR warm starts and a flow.
inline const char* const kAdhesiveDuctBody = R"(domain { size { x: 24e-6 y: 16e-6 z: 16e-6 } periodic_x: true }
gravity { z: -9.81 }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.65 pressure_gradient { x: 5e6 } }
particles {
  contact_model: JKR youngs_modulus: 0.99e9 poisson_ratio: 0.31 surface_energy: 3e-3
  restitution: 0.6 friction: 0.3 critical_rolling_angle: 0.01
  particle { radius: 2.5e-6 density: 1400 position { x: 6e-6 y: 8e-6 z: 8e-6 } velocity { x: 0.05 } }
  particle { radius: 2.5e-6 density: 1400 position { x: 11.01e-6 y: 8e-6 z: 8e-6 } }
  particle { radius: 2.5e-6 density: 1400 position { x: 16e-6 y: 8e-6 z: 2.5e-6 } }
  particle { radius: 2.5e-6 density: 1400 position { x: 20e-6 y: 5e-6 z: 11e-6 } }
}
)";

// A dataset of run.h5 read whole as T (mem_type: H5T_NATIVE_DOUBLE, H5T_NATIVE_INT64, ...).
template <class T>
std::vector<T> read_dataset(const fs::path& file, const std::string& dataset, hid_t mem_type) {
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  EXPECT_GE(f, 0) << file;
  hid_t d = H5Dopen2(f, dataset.c_str(), H5P_DEFAULT);
  EXPECT_GE(d, 0) << dataset;
  hid_t space = H5Dget_space(d);
  std::vector<T> v(std::size_t(H5Sget_simple_extent_npoints(space)));
  if (!v.empty()) H5Dread(d, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  H5Sclose(space);
  H5Dclose(d);
  H5Fclose(f);
  return v;
}

inline fs::path out_dir(const std::string& tag) {
  fs::path p = fs::temp_directory_path() / ("lbmdem_it_" + tag + "_" + std::to_string(getpid()));
  fs::remove_all(p);
  return p;
}

inline std::vector<std::string> h5_groups(const fs::path& file, const char* group) {
  std::vector<std::string> names;
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return {"<unreadable>"};
  hid_t g = H5Gopen2(f, group, H5P_DEFAULT);
  if (g >= 0) {
    hsize_t n = 0;
    H5Gget_num_objs(g, &n);
    for (hsize_t i = 0; i < n; ++i) {
      char buf[64];
      H5Gget_objname_by_idx(g, i, buf, sizeof buf);
      names.push_back(buf);
    }
    H5Gclose(g);
  }
  H5Fclose(f);
  return names;
}

// Every dataset of every frame, as raw bytes, by path.
inline std::map<std::string, std::string> frames(const fs::path& file) {
  std::map<std::string, std::string> out;
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return out;
  for (const char* group : {"/fields", "/particles"}) {
    for (const std::string& step : h5_groups(file, group)) {
      const std::string gpath = std::string(group) + "/" + step;
      hid_t g = H5Gopen2(f, gpath.c_str(), H5P_DEFAULT);
      hsize_t n = 0;
      H5Gget_num_objs(g, &n);
      for (hsize_t i = 0; i < n; ++i) {
        char name[64];
        H5Gget_objname_by_idx(g, i, name, sizeof name);
        hid_t d = H5Dopen2(g, name, H5P_DEFAULT);
        hid_t type = H5Dget_type(d);
        const std::size_t bytes = H5Dget_storage_size(d);
        std::string data(bytes, '\0');
        if (bytes > 0) H5Dread(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data());
        out[gpath + "/" + name] = data;
        H5Tclose(type);
        H5Dclose(d);
      }
      H5Gclose(g);
    }
  }
  H5Fclose(f);
  return out;
}

inline void expect_same_frames(const fs::path& reference, const fs::path& resumed) {
  const auto a = frames(reference), b = frames(resumed);
  ASSERT_FALSE(a.empty());
  std::vector<std::string> ka, kb;
  for (const auto& [k, v] : a) ka.push_back(k);
  for (const auto& [k, v] : b) kb.push_back(k);
  ASSERT_EQ(ka, kb);  // the same frames, none missing, none twice
  for (const auto& [k, v] : a) EXPECT_TRUE(v == b.at(k)) << k << " differs";
}

inline std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline std::string slurp_binary(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

struct Proc {
  pid_t pid = -1;
  int err_fd = -1;
  std::string err;
  void read_some() {
    char buf[4096];
    ssize_t k;
    while ((k = read(err_fd, buf, sizeof buf)) > 0) err.append(buf, std::size_t(k));
  }
};

// `env`: extra environment variables (name, value) of the child.
inline Proc start_coordinator(const std::vector<std::string>& args,
                              const std::vector<std::pair<std::string, std::string>>& env = {}) {
  int fds[2];
  EXPECT_EQ(pipe(fds), 0);
  Proc p;
  p.pid = fork();
  if (p.pid == 0) {
    for (const auto& [name, value] : env) setenv(name.c_str(), value.c_str(), 1);
    dup2(fds[1], 2);
    close(fds[0]);
    std::vector<char*> argv;
    static std::string exe = std::string(LBMDEM_BINARY_DIR) + "/coordinator";
    argv.push_back(exe.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(exe.c_str(), argv.data());
    _exit(127);
  }
  close(fds[1]);
  p.err_fd = fds[0];
  fcntl(p.err_fd, F_SETFL, O_NONBLOCK);
  return p;
}

inline bool alive(pid_t pid) { return kill(pid, 0) == 0; }

// Alive and not a zombie (a process whose parent has gone may wait for a reaper).
inline bool running(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat;
  if (!std::getline(in, stat)) return false;
  const auto close_paren = stat.rfind(')');
  return close_paren != std::string::npos && close_paren + 2 < stat.size() && stat[close_paren + 2] != 'Z' &&
         stat[close_paren + 2] != 'X';
}

}  // namespace it
