// Checkpoints (proto/checkpoint.proto): the complete state at the end of a step, each server's
// own bytes and the coordinator's part, written atomically to DIR/checkpoint.pb; and the way
// back: `coordinator resume` reads it, the servers get their states after their set-up.
#pragma once

#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <memory>
#include <string>

#include "checkpoint.pb.h"
#include "ledger.hpp"
#include "run.hpp"
#include "run_state.hpp"
#include "servers.hpp"

namespace coord {

struct ResumePoint {
  lbmdem::checkpoint::Checkpoint checkpoint;
};

// Refuses a run whose checkpoints could not be written (protobuf's 2 GiB), before any server
// starts. Throws InputError.
void check_checkpoint_size(const ResolvedScene& scene, const RunOptions& options);

// Writes out_dir/checkpoint.pb at state.step (its time counts as output).
void write_checkpoint(const ResolvedScene& scene, const RunOptions& options, const RunState& state, TimeLedger& ledger,
                      ServerSet& servers, std::ostream& log);

// read_checkpoint (run.hpp) on the bytes of a checkpoint file: checksum, format and identity
// (against run_dir's run.h5, if there is one). Throws InputError naming `label`.
std::shared_ptr<const ResumePoint> parse_checkpoint(const std::string& bytes, const std::string& label,
                                                    const std::filesystem::path& run_dir, ResolvedScene& scene,
                                                    std::int64_t* checkpoint_every);
// Appends the checksum field (checkpoint.proto) to a serialised Checkpoint without one.
void seal_checkpoint(std::string& bytes);

// Each server gets its state back (after its set-up), the run its own.
void restore_checkpoint(const lbmdem::checkpoint::Checkpoint& c, const ResolvedScene& scene, RunState& state,
                        TimeLedger& ledger, ServerSet& servers, std::ostream& log);

}  // namespace coord
