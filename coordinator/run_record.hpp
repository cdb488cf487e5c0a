// What a run leaves in its output directory: run.h5 and run.xdmf (the field and particle
// frames), series.csv and the progress line (one row per report), and summary.json at the end.
#pragma once

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "agglomerates.hpp"
#include "ledger.hpp"
#include "output.hpp"
#include "run.hpp"
#include "run_state.hpp"
#include "servers.hpp"

namespace coord {

// Refuses an output directory the run could not write (before any server starts, creating
// nothing): the path must be a directory or not exist yet, and its nearest existing ancestor a
// directory this process may write in. Throws InputError.
void check_output_dir(const std::filesystem::path& dir);

// Refuses a run whose output (output_bytes_estimate, scene.hpp) would not fit in the free space
// of the --out file system, before any server starts. Throws InputError naming the scene.
void check_output_space(const std::filesystem::path& dir, const ResolvedScene& scene);

// The line through the box centre along the largest component of the pressure gradient (x
// without one): a duct's centreline.
Centreline run_centreline(const ResolvedScene& scene);

// The agglomerates of the run's latest states and contact pairs, centres back in the box.
std::vector<Agglomerate> run_agglomerates(const ResolvedScene& scene, const RunState& state);

class RunRecord {
 public:
  RunRecord(const ResolvedScene& scene, const RunOptions& options, std::ostream& log, const RunState& state,
            TimeLedger& ledger, ServerSet& servers);
  ~RunRecord();
  RunRecord(const RunRecord&) = delete;
  RunRecord& operator=(const RunRecord&) = delete;

  // Once the servers have accepted the scene: the directory locked (DIR/run.lock; InputError
  // when another run holds it), run.h5 (new, or on resume kept up to `resume_step`),
  // series.csv likewise, and an earlier run's summary.json removed.
  void begin(std::int64_t resume_step);
  bool began() const { return began_; }

  void write_fields(std::int64_t step);
  void write_particles(std::int64_t step);
  // A series row and the progress line.
  void report(std::int64_t step);
  // Ends the progress line on a terminal.
  void end_progress_line();

  // Closes run.h5 and series.csv, each on its own; what failed is returned (empty: none).
  std::vector<std::string> close();
  // summary.json with the run's status and message (summary.cpp).
  void write_summary(const std::string& status, const std::string& message) const;

 private:
  void open_csv(const char* name, const char* header, std::int64_t keep_through_step, std::ofstream& out);
  void write_agglomerate_rows(std::int64_t step, const std::vector<Agglomerate>& groups);
  void lock_directory();

  const ResolvedScene& s_;
  const RunOptions& opt_;
  std::ostream& log_;
  const RunState& st_;
  TimeLedger& ledger_;
  ServerSet& servers_;
  std::unique_ptr<RunWriter> writer_;
  std::ofstream series_, agglomerates_;  // series.csv; agglomerates.csv (scenes with particles)
  int lock_fd_ = -1;                   // DIR/run.lock, held from begin() to the end of the run
  bool began_ = false;                 // the servers accepted the scene and the output was started
  bool tty_ = false;                   // the progress line rewrites itself on a terminal
  std::vector<double> last_ux_plane_;  // u_x on the duct error plane at the last field frame
  Centreline centreline_;              // agglomerate distances are measured from it
};

}  // namespace coord
