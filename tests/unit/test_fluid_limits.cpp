// Input limits of the fluid library found by fuzzing (tests/fuzz/corpus/fluid_service/regression-*):
// each set-up or particle state that used to overflow an integer or exhaust the memory is refused
// with std::invalid_argument naming the field, before anything is allocated.
#include <gtest/gtest.h>

#include <limits>
#include <string>

#include "fluid/fluid.hpp"

namespace {

template <class F>
void expect_refused(F&& f, const std::string& fragment) {
  try {
    f();
    ADD_FAILURE() << "not refused; expected a message with '" << fragment << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

fluid::FluidSetup box(int n) {
  fluid::FluidSetup s;
  s.nx = s.ny = s.nz = n;
  s.tau = 0.8;
  return s;
}

TEST(FluidLimits, CellCountBeyondInt64IsRefused) {
  fluid::FluidSetup s = box(std::numeric_limits<int>::max());
  expect_refused([&] { fluid::make_fluid_solver(s, fluid::Precision::kDouble); }, "beyond any machine");
}

TEST(FluidLimits, LatticeLargerThanTheMachineIsRefusedBeforeAllocating) {
  fluid::FluidSetup s = box(2000);  // 8e9 cells: 1.2 TB of populations
  expect_refused([&] { fluid::make_fluid_solver(s, fluid::Precision::kDouble); }, "more than this machine's");
}

TEST(FluidLimits, UnboundedThreadCountIsRefused) {
  fluid::FluidSetup s = box(8);
  s.threads = 100000;
  expect_refused([&] { fluid::make_fluid_solver(s, fluid::Precision::kDouble); }, "at most 4 per processor");
}

TEST(FluidLimits, ParticleFarOutsideOrLargerThanTheLatticeIsRefused) {
  auto solver = fluid::make_fluid_solver(box(16), fluid::Precision::kDouble);
  fluid::ParticleState p;
  p.id = 7;
  p.radius = 3;
  p.position = {8, 8, 1e300};  // finite, but its cell range does not fit an int
  expect_refused([&] { solver->set_particles({p}); }, "position on axis 2");
  p.position = {8, 8, 8};
  p.radius = 1e12;
  expect_refused([&] { solver->set_particles({p}); }, "radius must be");
  p.radius = 3;
  EXPECT_NO_THROW(solver->set_particles({p}));  // the same particle, in bounds
}

}  // namespace
