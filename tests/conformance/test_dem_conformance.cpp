// DEM conformance kit: the protocol behaviour every DEM process must show (proto/coupling.proto,
// common/transport.hpp, common/dem_step.hpp judge_dem_reply, coordinator/step_checks.cpp), checked against a
// process started from a command line with "{endpoint}". Instances: the C++ dem_server with each
// contact model (skipped when this build does not have the model), the Python DEM server, and
// LBMDEM_CONFORMANCE_COMMAND from the environment (skipped when unset), e.g.
//   LBMDEM_CONFORMANCE_COMMAND="my_dem --bind {endpoint}" LBMDEM_CONFORMANCE_MODEL=linear
//     build/tests/conformance/test_dem_conformance --gtest_filter='*custom*'
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "dem_process.hpp"

namespace {

using namespace conformance;

struct DemCommand {
  std::string name;     // test instance name
  std::string command;  // with {endpoint}; empty: instance skipped (skip_reason)
  std::string model;    // contact model to set up
  bool may_lack_model;  // a refusal to start with an unknown-model error skips instead of failing
  std::string skip_reason;
};

void PrintTo(const DemCommand& c, std::ostream* os) { *os << (c.command.empty() ? "(none)" : c.command); }

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::string(v) : fallback;
}

std::vector<DemCommand> dem_commands() {
  const std::string server = std::string(LBMDEM_BINARY_DIR) + "/dem_server";
  const std::string python = LBMDEM_PYTHON;
  std::vector<DemCommand> c;
  c.push_back({"cpp_linear", server + " --contact linear --bind {endpoint}", "linear", false, ""});
  c.push_back({"cpp_hertz_mindlin", server + " --contact hertz-mindlin --bind {endpoint}", "hertz-mindlin", true, ""});
  c.push_back({"cpp_jkr", server + " --contact jkr --bind {endpoint}", "jkr", true, ""});
  c.push_back({"python_linear",
               python.empty() ? std::string()
                              : python + " examples/python_dem/dem_server.py --bind {endpoint} --proto-dir " +
                                    LBMDEM_BINARY_DIR + "/python",
               "linear", false, "no Python 3 with pyzmq and protobuf was found at configure time (LBMDEM_PYTHON)"});
  c.push_back({"custom", env_or("LBMDEM_CONFORMANCE_COMMAND", ""), env_or("LBMDEM_CONFORMANCE_MODEL", "linear"), false,
               "LBMDEM_CONFORMANCE_COMMAND is not set"});
  return c;
}

bool lower_contains(std::string text, const std::string& what) {
  std::transform(text.begin(), text.end(), text.begin(), [](unsigned char ch) { return std::tolower(ch); });
  return text.find(what) != std::string::npos;
}

constexpr int kSubsteps = 7;

class DemConformance : public ::testing::TestWithParam<DemCommand> {
 protected:
  void SetUp() override {
    const DemCommand& p = GetParam();
    if (p.command.empty()) GTEST_SKIP() << p.skip_reason;
    const std::string stem = private_stem(p.name);
    endpoint_ = "ipc://" + stem + ".sock";
    socket_path_ = stem + ".sock";
    log_path_ = stem + ".log";
    process_.start(p.command, endpoint_, log_path_);
    client_ = make_client();
    // The first hello doubles as the start-up wait (a Python interpreter takes a moment).
    pb::Envelope hello;
    hello.mutable_hello()->set_client_name("dem_conformance");
    try {
      client_->set_timeout(20000ms);
      capabilities_ = client_->request(hello).capabilities();
      client_->set_timeout(10000ms);
    } catch (const ProcessExited&) {
      const std::string log = process_.log();
      const bool unknown_model =
          lower_contains(log, p.model) && (lower_contains(log, "unknown") || lower_contains(log, "must be one of") ||
                                           lower_contains(log, "not supported") || lower_contains(log, "no such"));
      if (p.may_lack_model && unknown_model)
        GTEST_SKIP() << "this build's DEM process has no contact model '" << p.model << "': " << log;
      FAIL() << "the DEM process exited before answering hello (status " << process_.exit_status().value_or(-1)
             << "): " << log;
    } catch (const std::exception& e) {
      FAIL() << "no answer to hello: " << e.what() << "; process output: " << process_.log();
    }
  }

  void TearDown() override {
    client_.reset();
    process_.stop();
    if (HasFailure() && !log_path_.empty()) std::cerr << "DEM process output:\n" << process_.log() << "\n";
    if (!socket_path_.empty()) std::remove(socket_path_.c_str());
    if (!log_path_.empty()) std::remove(log_path_.c_str());
  }

  std::unique_ptr<lbmdem::Client> make_client() {
    return std::make_unique<lbmdem::Client>(lbmdem::process_context(), GetParam().name, endpoint_, 10000ms,
                                            [this] { process_.check_alive(); });
  }

  // A small scene: two spheres about to collide above a wall, periodic along x.
  pb::Envelope setup_request(int substeps = kSubsteps) const {
    pb::Envelope env;
    auto* s = env.mutable_setup()->mutable_dem();
    for (double v : {0.0, 0.0, 0.0}) s->add_domain_lo(v);
    for (double v : {0.01, 0.01, 0.01}) s->add_domain_hi(v);
    s->set_periodic_x(true);
    for (double v : {0.0, 0.0, -9.81}) s->add_gravity(v);
    s->set_substep(1e-6);
    s->set_substeps_per_step(substeps);
    set_contact(*s, GetParam().model);
    auto* wall = s->add_walls();
    for (double v : {0.0, 0.0, 0.0}) wall->add_point(v);
    for (double v : {0.0, 0.0, 1.0}) wall->add_normal(v);
    add_particle(*s, 10, 5e-4, 2500, {4e-3, 5e-3, 5.1e-4}, {0.2, 0, -0.1});
    add_particle(*s, 11, 5e-4, 2500, {5.05e-3, 5e-3, 5.1e-4}, {-0.2, 0, 0});
    return env;
  }

  pb::Envelope advance_request(std::int64_t step, int substeps = kSubsteps) const {
    pb::Envelope env;
    env.set_step(step);
    env.mutable_advance()->set_steps(1);
    env.mutable_advance()->set_substeps(substeps);
    return env;
  }

  // Sends raw bytes; the reply, which must decode, carry the current protocol version and an
  // error status.
  pb::Envelope expect_error_reply(const std::string& bytes, const std::string& what) {
    pb::Envelope reply;
    const auto answer = raw_request(endpoint_, bytes);
    EXPECT_TRUE(answer.has_value()) << what << ": no reply within the timeout";
    if (!answer) return reply;
    EXPECT_TRUE(reply.ParseFromString(*answer)) << what << ": the reply does not decode as an Envelope";
    EXPECT_EQ(reply.protocol_version(), pb::CURRENT) << what;
    EXPECT_EQ(reply.status().code(), pb::Status::ERROR) << what << ": expected an error reply";
    EXPECT_FALSE(reply.status().message().empty()) << what << ": an error reply should say why";
    return reply;
  }

  pb::Envelope expect_error_reply(pb::Envelope request, const std::string& what) {
    if (request.protocol_version() == pb::VERSION_UNSPECIFIED) request.set_protocol_version(pb::CURRENT);
    if (request.sequence() == 0) request.set_sequence(1000 + next_sequence_++);
    pb::Envelope reply = expect_error_reply(serialize(request), what);
    EXPECT_EQ(reply.sequence(), request.sequence()) << what << ": an error reply echoes the sequence";
    return reply;
  }

  // The process still answers a well-formed request.
  void expect_still_serving(const std::string& after) {
    pb::Envelope hello;
    hello.mutable_hello()->set_client_name("dem_conformance");
    client_ = make_client();  // a fresh REQ socket (sequence numbers start again)
    try {
      EXPECT_EQ(client_->request(hello).capabilities().role(), "dem");
    } catch (const std::exception& e) {
      ADD_FAILURE() << "not serving after " << after << ": " << e.what();
    }
  }

  DemProcess process_;
  std::string endpoint_, socket_path_, log_path_;
  std::unique_ptr<lbmdem::Client> client_;
  pb::Capabilities capabilities_;
  int next_sequence_ = 0;
};

TEST_P(DemConformance, HandshakeReportsDemCapabilities) {
  pb::Envelope hello;
  hello.set_protocol_version(pb::CURRENT);
  hello.set_sequence(41);
  hello.set_step(0);
  hello.mutable_hello()->set_client_name("dem_conformance");
  hello.mutable_hello()->set_client_version("1");
  const auto answer = raw_request(endpoint_, serialize(hello));
  ASSERT_TRUE(answer.has_value()) << "no reply to hello";
  pb::Envelope reply;
  ASSERT_TRUE(reply.ParseFromString(*answer));
  EXPECT_EQ(reply.protocol_version(), pb::CURRENT);
  EXPECT_EQ(reply.sequence(), 41u);
  EXPECT_EQ(reply.status().code(), pb::Status::OK) << reply.status().message();
  ASSERT_TRUE(reply.has_capabilities());
  const auto& caps = reply.capabilities();
  EXPECT_EQ(caps.role(), "dem");
  EXPECT_FALSE(caps.server_name().empty());
  EXPECT_FALSE(caps.server_version().empty());
  ASSERT_GT(caps.contact_models_size(), 0);
  EXPECT_NE(std::find(caps.contact_models().begin(), caps.contact_models().end(), GetParam().model),
            caps.contact_models().end())
      << "capabilities do not list the contact model '" << GetParam().model << "'";
  EXPECT_EQ(capabilities_.role(), "dem");  // the start-up hello through lbmdem::Client
}

TEST_P(DemConformance, SetupIsAcknowledged) {
  const pb::Envelope reply = client_->request(setup_request());
  EXPECT_TRUE(reply.has_ack());
  EXPECT_EQ(reply.status().code(), pb::Status::OK);
}

TEST_P(DemConformance, AdvanceCountsSubstepsAndEchoesTheStep) {
  const pb::Envelope setup = setup_request();
  client_->request(setup);
  const int n = setup.setup().dem().particles().id_size();
  for (std::int64_t step = 1; step <= 5; ++step) {
    const pb::Envelope reply = client_->request(advance_request(step));
    ASSERT_TRUE(reply.has_advanced()) << "step " << step;
    const auto& a = reply.advanced();
    EXPECT_EQ(reply.step(), step);
    EXPECT_EQ(a.step(), step);
    EXPECT_EQ(a.substeps_done(), kSubsteps) << "step " << step;
    EXPECT_EQ(a.clock_substeps(), step * kSubsteps) << "step " << step;
    const auto& p = a.particles();
    ASSERT_EQ(p.id_size(), n);
    EXPECT_EQ(p.radius_size(), n);
    EXPECT_EQ(p.position_size(), 3 * n);
    EXPECT_EQ(p.velocity_size(), 3 * n);
    EXPECT_EQ(p.angular_velocity_size(), 3 * n);
    for (int i = 0; i < n; ++i) EXPECT_EQ(p.id(i), setup.setup().dem().particles().id(i));
    EXPECT_TRUE(a.health().finite());
    EXPECT_LE(a.health().max_overlap_ratio(), 0.5);
  }
}

TEST_P(DemConformance, AdvanceBeforeSetupIsRefused) {
  expect_error_reply(advance_request(1), "advance before setup");
  expect_still_serving("advance before setup");
  client_->request(setup_request());
  const pb::Envelope reply = client_->request(advance_request(1));
  EXPECT_EQ(reply.advanced().clock_substeps(), kSubsteps);
}

TEST_P(DemConformance, WrongSubstepsIsRefused) {
  client_->request(setup_request());
  expect_error_reply(advance_request(1, kSubsteps + 1), "advance with more sub-steps than set up");
  expect_error_reply(advance_request(1, 0), "advance with 0 sub-steps");
  expect_still_serving("wrong sub-steps");
  const pb::Envelope reply = client_->request(advance_request(1));  // refused requests did not advance
  EXPECT_EQ(reply.advanced().step(), 1);
  EXPECT_EQ(reply.advanced().clock_substeps(), kSubsteps);
}

TEST_P(DemConformance, WrongStepIsRefused) {
  client_->request(setup_request());
  expect_error_reply(advance_request(2), "advance skipping a step");
  expect_error_reply(advance_request(0), "advance to the current step");
  client_->request(advance_request(1));
  expect_error_reply(advance_request(1), "advance repeating a step");
  expect_still_serving("wrong step");
  const pb::Envelope reply = client_->request(advance_request(2));
  EXPECT_EQ(reply.advanced().step(), 2);
  EXPECT_EQ(reply.advanced().clock_substeps(), 2 * kSubsteps);
}

TEST_P(DemConformance, MalformedMessageIsAnsweredWithAnError) {
  const std::vector<std::string> garbage = {
      std::string("\xff\xff\xff\xff\xff", 5),       // an unterminated varint tag
      std::string("not a protocol buffer at all"),  // wire type 6 in the first tag
      std::string("\x12\x7f\x01", 3),               // a length-delimited field past the end
      std::string(),                                // empty: no version
  };
  for (std::size_t k = 0; k < garbage.size(); ++k)
    expect_error_reply(garbage[k], "malformed message #" + std::to_string(k));
  expect_still_serving("malformed messages");
  client_->request(setup_request());  // and still works normally
  EXPECT_EQ(client_->request(advance_request(1)).advanced().substeps_done(), kSubsteps);
}

TEST_P(DemConformance, WrongProtocolVersionIsRefused) {
  for (int version : {2, 0, 99}) {
    pb::Envelope hello;
    hello.set_protocol_version(static_cast<pb::Version>(version));
    hello.set_sequence(9);
    hello.mutable_hello()->set_client_name("dem_conformance");
    const pb::Envelope reply = expect_error_reply(serialize(hello), "protocol version " + std::to_string(version));
    EXPECT_EQ(reply.sequence(), 9u) << "version " << version << ": an error reply echoes the sequence";
    EXPECT_FALSE(reply.has_capabilities()) << "version " << version;
  }
  // A set-up with the wrong version is not applied either.
  pb::Envelope setup = setup_request();
  setup.set_protocol_version(static_cast<pb::Version>(2));
  setup.set_sequence(10);
  expect_error_reply(serialize(setup), "set-up with protocol version 2");
  expect_error_reply(advance_request(1), "advance after a refused set-up");
  expect_still_serving("wrong protocol versions");
}

TEST_P(DemConformance, UnknownRequestBodyIsAnsweredWithAnError) {
  pb::Envelope empty;  // no body
  expect_error_reply(empty, "envelope without a body");
  pb::Envelope unknown;  // a field this proto does not have (number 99, varint 1)
  unknown.set_protocol_version(pb::CURRENT);
  unknown.set_sequence(77);
  const pb::Envelope reply =
      expect_error_reply(serialize(unknown) + std::string("\x98\x06\x01", 3), "envelope with an unknown body");
  EXPECT_EQ(reply.sequence(), 77u);
  pb::Envelope reply_body;  // a body only servers send
  reply_body.mutable_capabilities()->set_role("dem");
  expect_error_reply(reply_body, "envelope with a reply body (capabilities)");
  pb::Envelope fluid_setup;  // a fluid set-up sent to a DEM process
  fluid_setup.mutable_setup()->mutable_fluid()->set_nx(4);
  expect_error_reply(fluid_setup, "fluid set-up");
  expect_still_serving("unknown bodies");
}

TEST_P(DemConformance, ShutdownIsAcknowledgedAndTheProcessExits) {
  client_->request(setup_request());
  client_->request(advance_request(1));
  pb::Envelope shutdown;
  shutdown.mutable_shutdown();
  const pb::Envelope reply = client_->request(shutdown);
  EXPECT_TRUE(reply.has_ack());
  const auto status = process_.wait_exit(5000ms);
  ASSERT_TRUE(status.has_value()) << "the DEM process still runs 5 s after acknowledging shutdown";
  EXPECT_EQ(*status, 0) << "exit status after shutdown";
}

INSTANTIATE_TEST_SUITE_P(Dem, DemConformance, ::testing::ValuesIn(dem_commands()),
                         [](const ::testing::TestParamInfo<DemCommand>& info) { return info.param.name; });

}  // namespace
