// The transport and the server codecs: envelopes, sequence echo, status, timeouts, and error
// replies (never a crash) for malformed messages, wrong versions and bad set-ups.
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <thread>

#include "dem_service.hpp"
#include "fluid_service.hpp"
#include "launch.hpp"
#include "transport.hpp"

namespace {

namespace pb = lbmdem::pb;
using namespace std::chrono_literals;

std::string endpoint(const char* tag) {
  static std::atomic<int> n{0};
  return std::string("inproc://test-protocol-") + tag + "-" + std::to_string(n++);
}

// A raw REQ peer, to send bytes the Client never would.
std::string raw_request(const std::string& ep, const std::string& bytes) {
  zmq::socket_t req(lbmdem::process_context(), zmq::socket_type::req);
  req.set(zmq::sockopt::linger, 0);
  req.set(zmq::sockopt::rcvtimeo, 5000);
  req.connect(ep);
  req.send(zmq::buffer(bytes), zmq::send_flags::none);
  zmq::message_t reply;
  EXPECT_TRUE(req.recv(reply));
  return reply.to_string();
}

struct FluidThread {
  std::string ep = endpoint("fluid");
  std::thread t{[ep = ep] { fluid_service::serve(lbmdem::process_context(), ep); }};
  ~FluidThread() {
    lbmdem::Client c(lbmdem::process_context(), "fluid_server", ep, 5000ms);
    pb::Envelope e;
    e.mutable_shutdown();
    c.request(e);
    t.join();
  }
};

TEST(Protocol, HelloReturnsCapabilitiesAndEchoesSequence) {
  FluidThread server;
  lbmdem::Client client(lbmdem::process_context(), "fluid_server", server.ep, 5000ms);
  pb::Envelope hello;
  hello.mutable_hello()->set_client_name("test");
  for (int i = 1; i <= 3; ++i) {
    const pb::Envelope reply = client.request(hello);
    EXPECT_EQ(reply.sequence(), std::uint64_t(i));
    EXPECT_EQ(reply.protocol_version(), lbmdem::kProtocolVersion);
    EXPECT_EQ(reply.status().code(), pb::Status::OK);
    EXPECT_EQ(reply.capabilities().role(), "fluid");
    EXPECT_TRUE(reply.capabilities().particles_in_fluid());
  }
}

TEST(Protocol, MalformedMessageGetsAnErrorReplyAndTheServerLives) {
  FluidThread server;
  pb::Envelope reply;
  ASSERT_TRUE(reply.ParseFromString(raw_request(server.ep, std::string("\xff\xff\xff\xff garbage", 12))));
  EXPECT_EQ(reply.status().code(), pb::Status::ERROR);
  EXPECT_NE(reply.status().message().find("malformed"), std::string::npos);
  // Wrong protocol version: refused with an error reply naming both versions.
  pb::Envelope old;
  old.set_protocol_version(pb::Version(7));
  old.set_sequence(5);
  old.mutable_hello();
  ASSERT_TRUE(reply.ParseFromString(raw_request(server.ep, old.SerializeAsString())));
  EXPECT_EQ(reply.status().code(), pb::Status::ERROR);
  EXPECT_EQ(reply.sequence(), 5u);
  EXPECT_NE(reply.status().message().find("protocol version 7"), std::string::npos);
  // An unknown request body: an error reply, not a crash.
  pb::Envelope odd;
  odd.set_protocol_version(lbmdem::kProtocolVersion);
  odd.mutable_ack();
  ASSERT_TRUE(reply.ParseFromString(raw_request(server.ep, odd.SerializeAsString())));
  EXPECT_EQ(reply.status().code(), pb::Status::ERROR);
  // Still serving.
  lbmdem::Client client(lbmdem::process_context(), "fluid_server", server.ep, 5000ms);
  pb::Envelope hello;
  hello.mutable_hello();
  EXPECT_TRUE(client.request(hello).has_capabilities());
}

TEST(Protocol, BadSetupIsAnErrorReplyNamingTheProblem) {
  FluidThread server;
  lbmdem::Client client(lbmdem::process_context(), "fluid_server", server.ep, 5000ms);
  pb::Envelope setup;
  auto* f = setup.mutable_setup()->mutable_fluid();
  f->set_nx(4);
  f->set_ny(4);
  f->set_nz(4);
  f->set_tau(0.5);
  try {
    client.request(setup);
    FAIL() << "tau = 0.5 accepted";
  } catch (const lbmdem::PeerError& e) {
    EXPECT_EQ(e.server(), "fluid_server");
    EXPECT_NE(std::string(e.what()).find("tau"), std::string::npos) << e.what();
  }
}

TEST(Protocol, ClientTimesOutOnASilentServer) {
  const std::string ep = endpoint("silent");
  zmq::socket_t rep(lbmdem::process_context(), zmq::socket_type::rep);
  rep.set(zmq::sockopt::linger, 0);
  rep.bind(ep);  // bound, never answers
  lbmdem::Client client(lbmdem::process_context(), "dem_server", ep, 300ms);
  pb::Envelope hello;
  hello.set_step(7);
  hello.mutable_hello();
  const auto t0 = std::chrono::steady_clock::now();
  try {
    client.request(hello);
    FAIL() << "no timeout";
  } catch (const lbmdem::PeerError& e) {
    EXPECT_EQ(e.step(), 7);
    EXPECT_NE(std::string(e.what()).find("no reply within 300 ms"), std::string::npos) << e.what();
  }
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GE(waited, 0.29);
  EXPECT_LT(waited, 3.0);  // generous: a loaded CI machine
}

// send() then receive() later: a reply that came while the caller worked is taken even when the
// timeout, counted from the send, has passed by the time receive() looks.
TEST(Protocol, ClientTakesAReplyThatCameWhileItWorkedPastTheTimeout) {
  const std::string ep = "inproc://late-receive";
  zmq::socket_t rep(lbmdem::process_context(), zmq::socket_type::rep);
  rep.bind(ep);
  std::thread server([&] {
    zmq::message_t m;
    if (!rep.recv(m)) return;
    pb::Envelope req;
    req.ParseFromArray(m.data(), int(m.size()));
    pb::Envelope reply;
    reply.set_protocol_version(lbmdem::kProtocolVersion);
    reply.set_sequence(req.sequence());
    reply.mutable_ack();
    rep.send(zmq::buffer(reply.SerializeAsString()), zmq::send_flags::none);  // at once
  });
  lbmdem::Client client(lbmdem::process_context(), "late", ep, 100ms);
  pb::Envelope hello;
  hello.mutable_hello();
  client.send(hello);
  std::this_thread::sleep_for(300ms);  // work: the timeout passes meanwhile
  EXPECT_TRUE(client.receive().has_ack());
  server.join();
  // Nothing sent back this time: the timeout, past already, is reported at once.
  client.send(hello);
  std::this_thread::sleep_for(150ms);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_THROW(client.receive(), lbmdem::PeerError);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 50ms);
}

TEST(Protocol, ClientRefusesGarbledAndWrongVersionReplies) {
  for (int mode = 0; mode < 3; ++mode) {
    const std::string ep = endpoint("liar");
    std::thread liar([ep, mode] {
      zmq::socket_t rep(lbmdem::process_context(), zmq::socket_type::rep);
      rep.set(zmq::sockopt::linger, 0);
      rep.bind(ep);
      zmq::message_t m;
      (void)rep.recv(m);
      pb::Envelope in;
      in.ParseFromArray(m.data(), int(m.size()));
      pb::Envelope out;
      out.set_protocol_version(mode == 1 ? pb::Version(2) : lbmdem::kProtocolVersion);
      out.set_sequence(mode == 2 ? in.sequence() + 1 : in.sequence());
      out.mutable_ack();
      const std::string bytes = mode == 0 ? std::string("\x0a\xff\xff\xff", 4) : out.SerializeAsString();
      rep.send(zmq::buffer(bytes), zmq::send_flags::none);
    });
    lbmdem::Client client(lbmdem::process_context(), "dem_server", ep, 2000ms);
    pb::Envelope hello;
    hello.mutable_hello();
    const char* expect[] = {"garbled", "protocol version 2", "sequence"};
    try {
      client.request(hello);
      ADD_FAILURE() << "mode " << mode << " accepted";
    } catch (const lbmdem::PeerError& e) {
      EXPECT_NE(std::string(e.what()).find(expect[mode]), std::string::npos) << e.what();
    }
    liar.join();
  }
}

TEST(Protocol, DemServiceRefusesContactParametersItCannotHonour) {
  dem_service::DemService service("linear");
  lbmdem::ServeResult result;
  pb::Envelope setup;
  auto* d = setup.mutable_setup()->mutable_dem();
  d->set_contact_model("linear");
  d->set_surface_energy(0.003);
  d->set_substeps_per_step(100);
  d->set_substep(1e-6);
  d->set_normal_stiffness(100);
  EXPECT_THROW(service.handle(setup, result), std::invalid_argument);
  d->set_surface_energy(0);
  d->set_contact_model("jkr");
  EXPECT_THROW(service.handle(setup, result), std::invalid_argument);
  EXPECT_THROW(dem_service::DemService("hertz"), std::invalid_argument);
}

TEST(Protocol, WorkAfterTheReplyRunsAfterItIsSentAndItsFailureIsReported) {
  const std::string ep = endpoint("after-reply");
  zmq::socket_t rep(lbmdem::process_context(), zmq::socket_type::rep);
  rep.set(zmq::sockopt::linger, 0);
  rep.bind(ep);
  std::atomic<bool> reply_seen{false}, work_saw_reply{false};
  int request_count = 0;
  auto handler = [&](const pb::Envelope&, lbmdem::ServeResult& result) {
    ++request_count;
    if (request_count == 1)  // waits (at most 5 s) until the client holds the reply
      result.after_reply = [&] {
        for (int i = 0; i < 500 && !reply_seen; ++i) std::this_thread::sleep_for(10ms);
        work_saw_reply = reply_seen.load();
      };
    if (request_count == 2) result.after_reply = [] { throw std::runtime_error("sweep failed"); };
    pb::Envelope reply;
    reply.mutable_ack();
    return reply;
  };
  bool stopped = false;  // serve() returns false only when its idle timeout ends it
  std::thread server([&] { stopped = lbmdem::serve(rep, handler, 20000ms); });
  {
    lbmdem::Client client(lbmdem::process_context(), "server", ep, 10000ms);
    pb::Envelope hello;
    hello.mutable_hello();
    client.request(hello);
    reply_seen = true;
    client.request(hello);  // answered after the first request's work; its own work throws
    try {
      client.request(hello);
      ADD_FAILURE() << "no error after the failed work";
    } catch (const lbmdem::PeerError& e) {
      EXPECT_NE(std::string(e.what()).find("the work left after an earlier reply failed: sweep failed"),
                std::string::npos)
          << e.what();
    }
    pb::Envelope shutdown;  // refused as well, but it ends the loop
    shutdown.mutable_shutdown();
    EXPECT_THROW(client.request(shutdown), lbmdem::PeerError);
  }
  server.join();
  EXPECT_TRUE(stopped);
  EXPECT_TRUE(work_saw_reply);  // the work ran only once the reply had arrived
  EXPECT_EQ(request_count, 2);  // the later requests were refused without reaching the handler
}

// The fluid set-up of the service tests: 16 x 12 x 12 cells, periodic in x, one thread, a body
// force `force_x` along x.
pb::Envelope small_fluid_setup(double tau, double force_x) {
  pb::Envelope setup;
  auto* f = setup.mutable_setup()->mutable_fluid();
  f->set_nx(16);
  f->set_ny(12);
  f->set_nz(12);
  f->set_periodic_x(true);
  f->set_tau(tau);
  for (double v : {force_x, 0.0, 0.0}) f->add_body_force(v);
  f->set_threads(1);
  return setup;
}

TEST(Protocol, FluidServiceAnswersLoadsBeforeTheSweepWithTheBitsOfAWholeStep) {
  // Advance with particles and no health asked: the reply carries the step's loads, says the
  // sweep comes after it, and the later replies count that sweep's time; loads and state equal a
  // solver that advances whole steps.
  fluid_service::FluidService service;
  lbmdem::ServeResult result;
  service.handle(small_fluid_setup(0.7, 1e-5), result);
  fluid::FluidSetup s;
  s.nx = 16;
  s.ny = 12;
  s.nz = 12;
  s.periodic = {true, false, false};
  s.tau = 0.7;
  s.body_force = {1e-5, 0, 0};
  s.threads = 1;
  auto whole = fluid::make_fluid_solver(s, fluid::Precision::kDouble);
  fluid::ParticleState p;
  p.id = 7;
  p.radius = 2.5;
  p.position = {5.0, 6.0, 6.0};
  p.velocity = {0.01, 0, 0};
  for (int step = 1; step <= 4; ++step) {
    p.position[0] += 0.3;
    pb::Envelope adv;
    adv.set_step(step);
    auto* a = adv.mutable_advance();
    a->set_steps(1);
    a->set_health(step == 4);  // a check step: a whole step before the reply
    auto* ps = a->mutable_particles();
    ps->add_id(p.id);
    ps->add_radius(p.radius);
    for (int d = 0; d < 3; ++d) {
      ps->add_position(p.position[d]);
      ps->add_velocity(p.velocity[d]);
      ps->add_angular_velocity(0);
    }
    const pb::Envelope reply = service.handle(adv, result);
    whole->set_particles({p});
    whole->advance(1);
    const auto& r = reply.advanced();
    EXPECT_EQ(r.step(), step);
    EXPECT_EQ(r.completes_after_reply(), step < 4);
    EXPECT_EQ(bool(result.after_reply), step < 4);
    if (step < 4) {  // the sweep is still to come: the lattice is between two steps, no snapshot
      pb::Envelope snap;
      snap.mutable_snapshot_request()->set_fields(true);
      lbmdem::ServeResult other;
      EXPECT_THROW(service.handle(snap, other), std::logic_error);
    }
    if (step > 1) {
      EXPECT_GT(r.deferred_seconds(), 0) << "step " << step;  // the previous sweep
    }
    EXPECT_GE(r.compute_seconds(), r.deferred_seconds());
    for (int d = 0; d < 3; ++d) {
      EXPECT_EQ(r.loads().force(d), whole->hydro_loads()[0].force[d]) << "step " << step;
      EXPECT_EQ(r.loads().torque(d), whole->hydro_loads()[0].torque[d]) << "step " << step;
    }
    lbmdem::run_after_reply(result);
    EXPECT_TRUE(result.failed_after_reply.empty());
  }
  pb::Envelope snap;
  snap.mutable_snapshot_request()->set_fields(true);
  const pb::Envelope reply = service.handle(snap, result);
  const fluid::Fields expected = whole->fields();
  ASSERT_EQ(reply.snapshot().velocity_size(), static_cast<int>(expected.velocity.size()));
  for (int i = 0; i < reply.snapshot().velocity_size(); ++i)
    ASSERT_EQ(reply.snapshot().velocity(i), expected.velocity[std::size_t(i)]) << "entry " << i;
}

// The direct path at the fluid service (Advance.dem_link) against a real DEM service: it takes
// the steps asked for, and stops early where the coordinator would refuse the DEM's reply and
// when its batch time is up; an incomplete link, or a service without a context, is refused.
TEST(Protocol, FluidServiceOnTheDirectPathStopsWhereTheCoordinatorWouldAndWhenItsTimeIsUp) {
  const std::string ep = "inproc://direct-path-protocol";
  std::thread dem([&] { dem_service::serve(lbmdem::process_context(), ep, "linear", 20s); });
  lbmdem::Client client(lbmdem::process_context(), "dem_server", ep, 5000ms);
  {
    pb::Envelope ds;
    auto* d = ds.mutable_setup()->mutable_dem();
    for (double v : {0.0, 0.0, 0.0}) d->add_domain_lo(v);
    for (double v : {16e-6, 12e-6, 12e-6}) d->add_domain_hi(v);
    d->set_periodic_x(true);
    d->set_fluid_density(1000);
    d->set_substep(1e-9);
    d->set_substeps_per_step(100);
    d->set_contact_model("linear");
    d->set_normal_stiffness(20);
    d->set_restitution(0.5);
    d->set_friction(0.3);
    auto* p = d->mutable_particles();
    p->add_id(7);
    p->add_radius(2.5e-6);
    for (double v : {5e-6, 6e-6, 6e-6}) p->add_position(v);
    for (double v : {0.01, 0.0, 0.0}) p->add_velocity(v);
    for (int a = 0; a < 3; ++a) p->add_angular_velocity(0);
    d->add_density(2500);
    client.request(ds);
  }
  fluid_service::FluidService service(&lbmdem::process_context());
  lbmdem::ServeResult result;
  service.handle(small_fluid_setup(0.8, 0), result);
  pb::Envelope hello;
  hello.mutable_hello();
  EXPECT_TRUE(service.handle(hello, result).capabilities().dem_client());
  // Advance from `from` by `steps` with the link; particle 7 at its lattice position (dx 1 um).
  auto advance = [&](std::int64_t from, std::int64_t steps, double batch_seconds, double max_overlap,
                     double max_speed = 0) {
    pb::Envelope env;
    env.set_step(from + steps);
    auto* a = env.mutable_advance();
    a->set_steps(steps);
    a->set_health(true);
    auto* ps = a->mutable_particles();
    ps->add_id(7);
    ps->add_radius(2.5);
    for (double v : {5.0 + 0.001 * from, 6.0, 6.0}) ps->add_position(v);
    for (int k = 0; k < 3; ++k) ps->add_velocity(0), ps->add_angular_velocity(0);
    auto* l = a->mutable_dem_link();
    l->set_endpoint(ep);
    l->set_dx(1e-6);
    l->set_dt(1e-7);
    l->set_rho0(1000);
    for (int k = 0; k < 3; ++k) l->add_origin(0);
    l->set_substeps(100);
    l->set_timeout_seconds(5);
    l->set_max_overlap_ratio(max_overlap);
    l->set_max_particle_speed(max_speed);
    l->set_batch_seconds(batch_seconds);
    l->set_contacts_at_end(true);
    return env;
  };
  {  // three steps, all taken: the DEM's last reply, its clock, the fluid's health at the target
    const pb::Envelope r = service.handle(advance(0, 3, 60, 0.5), result);
    EXPECT_EQ(r.advanced().step(), 3);
    const auto& c = r.advanced().coupled();
    EXPECT_TRUE(c.dem_failure().empty()) << c.dem_failure();
    EXPECT_EQ(c.dem_step(), 3);
    EXPECT_EQ(c.dem().clock_substeps(), 300);
    ASSERT_EQ(c.dem().particles().id_size(), 1);
    ASSERT_EQ(c.loads().force_size(), 3);
    EXPECT_NE(c.loads().force(0), 0);  // SI loads of a sphere moving through fluid at rest
    EXPECT_TRUE(r.advanced().health().finite());
    EXPECT_GT(c.dem_compute_seconds(), 0);
  }
  {  // no batch time: one step, then the reply; no health, since it stopped before the target
    const pb::Envelope r = service.handle(advance(3, 3, 0, 0.5), result);
    EXPECT_EQ(r.advanced().step(), 4);
    EXPECT_EQ(r.advanced().coupled().dem_step(), 4);
    EXPECT_FALSE(r.advanced().has_health());
  }
  {  // an overlap limit no reply meets (-1): the first reply is one the coordinator refuses
    const pb::Envelope r = service.handle(advance(4, 3, 60, -1), result);
    EXPECT_EQ(r.advanced().step(), 5);
    EXPECT_EQ(r.advanced().coupled().dem_step(), 5);
  }
  {  // a speed limit below the sphere's speed (it starts at 1 cm/s): refused at the first reply
    const pb::Envelope r = service.handle(advance(5, 3, 60, 0.5, 1e-6), result);
    EXPECT_EQ(r.advanced().step(), 6);
    EXPECT_EQ(r.advanced().coupled().dem_step(), 6);
    EXPECT_GT(r.advanced().coupled().dem().health().max_speed(), 1e-6);
  }
  {  // an incomplete or unbounded link changes nothing
    pb::Envelope env = advance(6, 1, 60, 0.5);
    env.mutable_advance()->mutable_dem_link()->clear_origin();
    EXPECT_THROW(service.handle(env, result), std::invalid_argument);
    env = advance(6, 1, 60, 0.5);
    env.mutable_advance()->mutable_dem_link()->set_timeout_seconds(HUGE_VAL);
    EXPECT_THROW(service.handle(env, result), std::invalid_argument);
    env = advance(6, 1, NAN, 0.5);
    EXPECT_THROW(service.handle(env, result), std::invalid_argument);
    fluid_service::FluidService without_context;
    EXPECT_FALSE(without_context.handle(hello, result).capabilities().dem_client());
  }
  {  // the DEM and the fluid are still at step 6: the next request takes them on
    const pb::Envelope r = service.handle(advance(6, 1, 60, 0.5), result);
    EXPECT_EQ(r.advanced().step(), 7);
    EXPECT_EQ(r.advanced().coupled().dem().clock_substeps(), 700);
  }
  pb::Envelope shutdown;
  shutdown.mutable_shutdown();
  client.request(shutdown);
  dem.join();
}

}  // namespace

// --- Time slices (launch.hpp) ---------------------------------------------------------------

namespace {

// se.slice of a /proc/.../sched file in ns, or -1.
long long slice_in(const std::string& sched_file) {
  std::ifstream in(sched_file);
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("se.slice", 0) == 0) return std::stoll(line.substr(line.find(':') + 1));
  return -1;
}

}  // namespace

TEST(Launch, ShortSliceForTheDemAndTheCoordinatorDefaultForTheFluid) {
  // A thread's slice, and a child's: set_time_slice(kShortSliceNs) gives 100 us, 0 the default
  // again, LBMDEM_SHORT_SLICE=0 refuses; a child spawned with 0 gets the default whatever its
  // parent's slice, one spawned with kShortSliceNs the short one. Where the kernel has no
  // custom slices (before 6.12) there is nothing to check.
  std::thread([] {
    if (!coord::set_time_slice(coord::kShortSliceNs)) GTEST_SKIP() << "no custom time slices on this kernel";
    EXPECT_EQ(slice_in("/proc/thread-self/sched"), static_cast<long long>(coord::kShortSliceNs));
    const std::string out = ::testing::TempDir() + "lbmdem_slice_" + std::to_string(getpid());
    for (std::uint64_t child : {std::uint64_t(0), coord::kShortSliceNs}) {
      auto p = coord::ChildProcess::shell("slice", "cat /proc/self/sched > " + out, child);
      ASSERT_TRUE(p->wait_exit(std::chrono::seconds(10)));
      const long long got = slice_in(out);
      if (child == 0)
        EXPECT_GT(got, static_cast<long long>(coord::kShortSliceNs));  // the default (0.7 ms x f(CPUs))
      else
        EXPECT_EQ(got, static_cast<long long>(child));
    }
    std::remove(out.c_str());
    EXPECT_TRUE(coord::set_time_slice(0));
    const long long normal = slice_in("/proc/thread-self/sched");
    EXPECT_GT(normal, static_cast<long long>(coord::kShortSliceNs));
    setenv("LBMDEM_SHORT_SLICE", "0", 1);
    EXPECT_FALSE(coord::set_time_slice(coord::kShortSliceNs));
    unsetenv("LBMDEM_SHORT_SLICE");
    EXPECT_EQ(slice_in("/proc/thread-self/sched"), normal);
  }).join();
}
