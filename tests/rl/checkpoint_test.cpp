#include <Eigen/Core>
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <cstring>
#include <limits>
#include <fstream>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <unistd.h>
#include <utility>
#include <vector>

import sac.envs;

#include "../support/agent_hash.hpp"
#include "../support/files.hpp"
#include "../support/printable_ascii.hpp"
#include "test_envs.hpp"

namespace checkpoint_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
namespace fs = std::filesystem;
using sac::nn::Hidden;
using SmallAgent = sac::rl::Agent<3, 1, Hidden<16, 16>>;
using SmallTrainer = sac::rl::Trainer<sac::envs::Pendulum, 3, 1, Hidden<16, 16>>;
using SmallTd3 = sac::rl::Td3Agent<3, 1, Hidden<16, 16>>;
using SmallTd3Trainer = sac::rl::Trainer<sac::envs::Pendulum, 3, 1, Hidden<16, 16>, SmallTd3>;
using SmallPpo = sac::rl::PpoAgent<3, 1, Hidden<16, 16>>;

fs::path temp_dir() { return sac::test::temp_dir("sac-ckpt-test"); }

sac::rl::SacOptions small_options() {
  sac::rl::SacOptions o;
  o.batch_size = 16;
  return o;
}

sac::rl::TrainOptions small_train() {
  sac::rl::TrainOptions t;
  t.total_steps = 700;
  t.start_steps = 100;
  t.buffer_capacity = 500;  // the ring wraps before the end
  t.eval_episodes = 1;
  t.seed = 3;
  return t;
}

using sac::test::agent_hash;

sac::rl::Td3Options small_td3_options(bool ddpg = false) {
  sac::rl::Td3Options o = ddpg ? sac::rl::ddpg_options() : sac::rl::Td3Options{};
  o.batch_size = 16;
  return o;
}

// TD3 (or DDPG) after 174 steps: 74 updates, an even count, so TD3's next update (the 75th) is a
// critic-only one that reports the last actor loss.
SmallTd3 trained_td3(std::uint64_t seed, bool ddpg = false) {
  auto agent = SmallTd3::create(small_td3_options(ddpg), seed).value();
  sac::envs::Pendulum env, eval;
  auto t = small_train();
  t.total_steps = 174;
  REQUIRE(sac::rl::train(agent, env, eval, t).has_value());
  REQUIRE(agent.updates() == 74);
  return agent;
}

// A fingerprint of everything a PPO agent holds.
std::uint64_t agent_hash(const SmallPpo& a) {
  std::uint64_t h = sac::nn::hash_bits(a.actor().parameters());
  h = sac::nn::hash_bits(a.critic().parameters(), h);
  h = sac::nn::hash_bits(a.log_std(), h);
  h = sac::nn::hash_bits(a.optimizer().first_moments(), h);
  h = sac::nn::hash_bits(a.optimizer().second_moments(), h);
  const auto& o = a.observation_statistics();
  h = sac::nn::hash_bits(std::vector<double>{o.mean()[0], o.mean()[1], o.mean()[2], o.variance()[0], o.variance()[1], o.variance()[2],
                                             o.count(), a.optimizer().options().lr},
                         h);
  for (std::uint64_t w : a.rng().state()) h = h * 31 + w;
  for (std::uint64_t w : a.shuffle_rng().state()) h = h * 37 + w;
  for (std::uint32_t i : a.epoch_order()) h = h * 41 + i;
  return h + std::uint64_t(a.optimizer().steps());
}

sac::rl::PpoOptions small_ppo_options() {
  sac::rl::PpoOptions o;
  o.rollout_steps = 32;
  o.minibatch_size = 8;
  o.epochs = 2;
  return o;
}

// PPO after train_ppo for 100 steps: three rollouts learnt from, the lr annealed, the observation
// statistics moved.
SmallPpo trained_ppo(std::uint64_t seed, const sac::rl::PpoOptions& o = small_ppo_options()) {
  auto agent = SmallPpo::create(o, seed).value();
  sac::envs::Pendulum env, eval;
  sac::rl::PpoTrainOptions t;
  t.total_steps = 100;
  t.eval_episodes = 1;
  t.seed = seed;
  REQUIRE(sac::rl::train_ppo(agent, env, eval, t).has_value());
  REQUIRE(agent.optimizer().steps() == 3 * 2 * 4);
  return agent;
}

SmallAgent trained_agent(std::uint64_t seed) {
  auto agent = SmallAgent::create(small_options(), seed).value();
  sac::envs::Pendulum env, eval;
  auto t = small_train();
  t.total_steps = 200;
  REQUIRE(sac::rl::train(agent, env, eval, t).has_value());
  return agent;
}

// Trains a new `TrainerT` (its agent from `options` and `seed`, small_train()'s loop on fresh
// tasks) for `steps` steps and saves its checkpoint at `path`.
template <class TrainerT, class Options>
void save_trained_run(const fs::path& path, const Options& options, std::uint64_t seed, long long steps) {
  using Task = std::remove_reference_t<decltype(std::declval<TrainerT&>().env())>;
  auto agent = TrainerT::AgentType::create(options, seed).value();
  Task env, eval;
  TrainerT trainer(agent, env, eval, small_train());
  REQUIRE(trainer.run(steps).has_value());
  REQUIRE(sac::rl::save_checkpoint(path, trainer).has_value());
}

// Saves `a` at `path` and loads it into `b`, an agent of another seed: b then holds all that a
// holds (agent_hash), which it did not before.
template <class AgentT>
void check_round_trip(const fs::path& path, const AgentT& a, AgentT& b) {
  REQUIRE(sac::rl::save_agent(path, a).has_value());
  CHECK(agent_hash(a) != agent_hash(b));
  REQUIRE(sac::rl::load_agent(path, b).has_value());
  CHECK(agent_hash(a) == agent_hash(b));
}

using sac::test::read_bytes;
void write_bytes(const fs::path& p, const std::vector<char>& b) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(b.data(), std::streamsize(b.size()));
}
// A file's bytes with the first `from` in its header text replaced by `to`, of the same length, so
// that the offsets stand (the checksum covers the data only).
std::vector<char> replaced(std::vector<char> bytes, const std::string& from, const std::string& to) {
  REQUIRE(from.size() == to.size());
  const auto at = std::search(bytes.begin(), bytes.end(), from.begin(), from.end());
  REQUIRE(at != bytes.end());
  std::copy(to.begin(), to.end(), at);
  return bytes;
}

// The JSON header of the safetensors file at `path` (after its 8-byte length).
std::string header_of(const fs::path& path) {
  const std::vector<char> bytes = read_bytes(path);
  std::uint64_t n = 0;
  REQUIRE(bytes.size() >= 8);
  std::memcpy(&n, bytes.data(), 8);
  REQUIRE(n <= bytes.size() - 8);
  return std::string(bytes.data() + 8, std::size_t(n));
}

// The safetensors file `bytes` with tensor `name`'s first bytes replaced by `value`'s and the
// checksum recomputed: a file that is well formed and passes the checksum but holds a bad value.
template <class T>
std::vector<char> with_value(std::vector<char> bytes, const std::string& name, const T& value) {
  std::uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  const std::string header(bytes.data() + 8, std::size_t(n));
  const std::size_t entry = header.find("\"" + name + "\":{");
  REQUIRE(entry != std::string::npos);
  const std::size_t offsets = header.find("\"data_offsets\":[", entry);
  REQUIRE(offsets != std::string::npos);
  const std::size_t begin = std::stoull(header.substr(offsets + 16));
  std::memcpy(bytes.data() + 8 + n + begin, &value, sizeof(T));
  const auto* data = reinterpret_cast<const std::byte*>(bytes.data() + 8 + n);
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(sac::fnv1a({data, bytes.size() - 8 - n})));
  const std::string key = "\"checksum_fnv1a64\":\"";
  const std::size_t sum = header.find(key);
  REQUIRE(sum != std::string::npos);
  std::memcpy(bytes.data() + 8 + sum + key.size(), hex, 16);
  return bytes;
}

// Loads `bytes` with each header byte replaced by each character that JSON's structure turns on,
// by ESC and by a byte outside ASCII (and by itself with its low bit flipped), then cut at every
// length up to 64 bytes past the header. `load(path)` returns the load's result and whether the
// target is as it was. A refused load must name why, in printable ASCII (what it quotes of the
// file, printable() quotes), and change nothing; a load may succeed only when the byte changed
// lies in a metadata entry of `unread` (its key or value: text the load does not read).
template <class Load>
void sweep_header(const std::vector<char>& bytes, const fs::path& path, const std::vector<std::string>& unread, Load load) {
  std::uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  REQUIRE(n < bytes.size());
  const std::string header(bytes.data() + 8, std::size_t(n));
  auto in_unread = [&](std::size_t i) {
    for (const std::string& key : unread) {
      const std::size_t entry = header.find("\"" + key + "\":\"");
      REQUIRE(entry != std::string::npos);
      const std::size_t value_end = header.find('"', entry + key.size() + 4);
      if (i >= 8 + entry && i <= 8 + value_end) return true;
    }
    return false;
  };
  int loaded = 0, refused = 0;
  auto attempt = [&](const std::vector<char>& file, std::size_t changed) {
    write_bytes(path, file);
    const auto [result, unchanged] = load(path);
    if (result.has_value()) {
      ++loaded;
      if (changed >= 8 + n) {
        FAIL("a file cut to " << file.size() << " bytes loaded");
      } else if (changed < 8) {
        FAIL("a file whose header length's byte " << changed << " changed loaded");
      } else if (!in_unread(changed)) {
        const std::size_t at = changed - 8, from = at < 40 ? 0 : at - 40;
        FAIL("a file changed at byte " << changed << " (header byte " << at << " of '" << header.substr(from, 80) << "') to "
                                       << int(file[changed]) << " loaded");
      }
    } else {
      ++refused;
      if (!unchanged) FAIL("a refused load changed the target: " << result.error().message());
      if (result.error().detail.empty()) FAIL("an error without a detail");
      if (!sac::test::printable_ascii(result.error().detail)) {
        FAIL("an error that quotes the file's bytes as they are (a terminal would run an escape sequence): "
             << sac::printable(result.error().detail));
      }
    }
  };
  for (std::size_t i = 0; i < 8 + n; ++i) {
    for (char c : {'\0', '"', '\\', '{', '}', '[', ']', ',', ':', '9', '\x1b', '\xc3', char(bytes[i] ^ 1)}) {
      if (c == bytes[i]) continue;
      std::vector<char> file = bytes;
      file[i] = c;
      attempt(file, i);
    }
  }
  for (std::size_t keep = 0; keep < 8 + n + 64; ++keep) attempt({bytes.begin(), bytes.begin() + std::ptrdiff_t(keep)}, bytes.size());
  MESSAGE(loaded << " loaded, " << refused << " refused; header " << n << " bytes");
  CHECK(refused > 10 * std::int64_t(n));
}
}  // namespace

TEST_CASE("an agent round-trips through a checkpoint bit for bit") {
  const fs::path dir = temp_dir();
  SmallAgent a = trained_agent(1);
  SmallAgent b = SmallAgent::create(small_options(), 99).value();
  check_round_trip(dir / "agent.safetensors", a, b);
  CHECK(sac::nn::bitwise_equal(a.target_critic().q2_network().parameters(), b.target_critic().q2_network().parameters()));
  CHECK(a.critic_optimizer().steps() == b.critic_optimizer().steps());
  fs::remove_all(dir);
}

TEST_CASE("a TD3 or DDPG agent round-trips through a checkpoint bit for bit, and its next updates are the same") {
  const fs::path dir = temp_dir();
  for (bool ddpg : {false, true}) {
    CAPTURE(ddpg);
    SmallTd3 a = trained_td3(1, ddpg);
    SmallTd3 b = SmallTd3::create(small_td3_options(ddpg), 99).value();
    check_round_trip(dir / "td3.safetensors", a, b);
    CHECK(b.updates() == 74);
    CHECK(b.last_actor_loss() == a.last_actor_loss());
    // The same batch into both: the same stats (the policy_delay phase, the reported actor loss)
    // and the same parameters after, for a critic-only update and the actor update after it.
    sac::rl::ReplayBuffer<3, 1> buffer(64);
    sac::Rng rng(5);
    auto uniform3 = [&] { return sac::rl::Observation<3>(rng.uniform(-1.0f, 1.0f), rng.uniform(-1.0f, 1.0f), rng.uniform(-8.0f, 8.0f)); };
    for (int i = 0; i < 64; ++i) {
      const sac::rl::Observation<3> s0 = uniform3(), s1 = uniform3();
      buffer.add(s0, sac::rl::Action<1>(rng.uniform(-1.0f, 1.0f)), rng.uniform(-16.0f, 0.0f), s1, i % 9 == 0);
    }
    SmallTd3::Batch batch(16);
    for (int k = 0; k < 2; ++k) {
      buffer.sample(rng, batch);
      const sac::rl::UpdateStats sa = a.update(batch), sb = b.update(batch);
      CHECK(sa.critic_loss == sb.critic_loss);
      CHECK(sa.actor_loss == sb.actor_loss);
      CHECK(agent_hash(a) == agent_hash(b));
    }
    CHECK(a.act(sac::rl::Observation<3>::Ones(), sac::rl::ActMode::stochastic) == b.act(sac::rl::Observation<3>::Ones(), sac::rl::ActMode::stochastic));
    const std::string header = header_of(dir / "td3.safetensors");
    CHECK(header.find("\"agent\":\"td3\"") != std::string::npos);
    CHECK(header.find(ddpg ? "\"critics\":\"1\"" : "\"critics\":\"2\"") != std::string::npos);
    CHECK(header.find("\"target.actor.l0.weight\":{\"dtype\":\"F32\",\"shape\":[16,3]") != std::string::npos);
    CHECK(header.find("policy_delay=" + std::to_string(ddpg ? 1 : 2)) != std::string::npos);
  }
  fs::remove_all(dir);
}

TEST_CASE("a PPO agent round-trips through a checkpoint bit for bit: it acts, evaluates and trains on in the same bits") {
  const fs::path dir = temp_dir();
  SmallPpo a = trained_ppo(1);
  SmallPpo b = SmallPpo::create(small_ppo_options(), 99).value();
  check_round_trip(dir / "ppo.safetensors", a, b);
  CHECK(b.optimizer().options().lr < small_ppo_options().lr);  // the annealed rate came back
  CHECK(b.observation_statistics().count() > 100);
  for (const auto mode : {sac::rl::ActMode::deterministic, sac::rl::ActMode::stochastic}) {
    const sac::rl::Observation<3> s(0.5f, -0.8f, 2.0f);
    CHECK(a.act(s, mode) == b.act(s, mode));
  }
  // A new train_ppo call from each: the same rollouts, updates and evaluation.
  sac::rl::PpoTrainOptions t;
  t.total_steps = 64;
  t.eval_episodes = 1;
  t.seed = 8;
  sac::envs::Pendulum env_a, eval_a, env_b, eval_b;
  const auto ra = sac::rl::train_ppo(a, env_a, eval_a, t), rb = sac::rl::train_ppo(b, env_b, eval_b, t);
  REQUIRE(ra.has_value());
  REQUIRE(rb.has_value());
  CHECK(ra->final_eval.mean_return == rb->final_eval.mean_return);
  CHECK(agent_hash(a) == agent_hash(b));
  const std::string header = header_of(dir / "ppo.safetensors");
  CHECK(header.find("\"agent\":\"ppo\"") != std::string::npos);
  CHECK(header.find("\"critic.l2.weight\":{\"dtype\":\"F32\",\"shape\":[1,16]") != std::string::npos);
  CHECK(header.find("\"ppo.epoch_order\":{\"dtype\":\"U64\",\"shape\":[32]") != std::string::npos);
  fs::remove_all(dir);
}

TEST_CASE("a PPO checkpoint whose values are impossible, or whose rollout or normalisation differ, is refused and changes nothing") {
  const fs::path dir = temp_dir();
  SmallPpo a = trained_ppo(2);
  REQUIRE(sac::rl::save_agent(dir / "ppo.safetensors", a).has_value());
  const std::vector<char> bytes = read_bytes(dir / "ppo.safetensors");
  SmallPpo target = SmallPpo::create(small_ppo_options(), 7).value();
  const std::uint64_t before = agent_hash(target);
  auto refused = [&](const std::vector<char>& file, const std::string& message) {
    write_bytes(dir / "bad.safetensors", file);
    const auto r = sac::rl::load_agent(dir / "bad.safetensors", target);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().message() == message);
    CHECK(agent_hash(target) == before);
  };
  const std::uint64_t order_first = a.epoch_order()[0], duplicate = a.epoch_order()[1];
  REQUIRE(order_first != duplicate);
  refused(with_value(bytes, "ppo.epoch_order", duplicate), "corrupt_data: checkpoint's ppo.epoch_order is not a permutation of the rollout's steps");
  refused(with_value(bytes, "ppo.epoch_order", std::uint64_t(1) << 40), "corrupt_data: checkpoint's ppo.epoch_order is not a permutation of the rollout's steps");
  refused(with_value(bytes, "obs_norm.var", -1.0),
          "corrupt_data: checkpoint's observation statistics are not finite, or a variance is negative, or the count not positive");
  refused(with_value(bytes, "obs_norm.count", 0.0),
          "corrupt_data: checkpoint's observation statistics are not finite, or a variance is negative, or the count not positive");
  refused(with_value(bytes, "optim.lr", 0.0), "corrupt_data: checkpoint's optim.lr is not a positive finite rate");
  refused(with_value(bytes, "log_std", std::numeric_limits<float>::quiet_NaN()), "corrupt_data: checkpoint's log_std holds NaN or Inf");
  refused(with_value(bytes, "rng.shuffle", std::array<std::uint64_t, 4>{}), "corrupt_data: all-zero random state");
  sac::rl::PpoOptions longer = small_ppo_options();
  longer.rollout_steps = 64;
  SmallPpo other = SmallPpo::create(longer, 7).value();
  auto r = sac::rl::load_agent(dir / "ppo.safetensors", other);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().message() == "mismatch: checkpoint's agent has rollout_steps 32, this agent 64");
  sac::rl::PpoOptions raw = small_ppo_options();
  raw.normalize_observations = false;
  SmallPpo unnormalised = SmallPpo::create(raw, 7).value();
  r = sac::rl::load_agent(dir / "ppo.safetensors", unnormalised);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().message() == "mismatch: checkpoint's agent has normalize_observations true, this agent false");
  SmallAgent sac_agent = SmallAgent::create(small_options(), 7).value();
  r = sac::rl::load_agent(dir / "ppo.safetensors", sac_agent);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().message() == "mismatch: checkpoint holds a ppo agent, this agent is sac");
  // A diverged PPO agent is not saved.
  a.log_std()[0] = std::numeric_limits<float>::infinity();
  const auto saved = sac::rl::save_agent(dir / "ppo.safetensors", a);
  REQUIRE_FALSE(saved.has_value());
  CHECK(saved.error().message() == "non_finite: the agent's log_std holds NaN or Inf: nothing written");
  CHECK(read_bytes(dir / "ppo.safetensors") == bytes);
  fs::remove_all(dir);
}

TEST_CASE("a checkpoint of another kind of agent, or another critic count, is a mismatch and changes nothing") {
  const fs::path dir = temp_dir();
  REQUIRE(sac::rl::save_agent(dir / "sac.safetensors", trained_agent(2)).has_value());
  REQUIRE(sac::rl::save_agent(dir / "td3.safetensors", trained_td3(2)).has_value());
  REQUIRE(sac::rl::save_agent(dir / "ddpg.safetensors", trained_td3(2, true)).has_value());
  auto refused = [](const sac::Expected<void>& r, const std::string& message) {
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().message() == message);
  };
  SmallAgent sac_agent = SmallAgent::create(small_options(), 7).value();
  const std::uint64_t sac_before = agent_hash(sac_agent);
  refused(sac::rl::load_agent(dir / "td3.safetensors", sac_agent), "mismatch: checkpoint holds a td3 agent, this agent is sac");
  CHECK(agent_hash(sac_agent) == sac_before);
  SmallTd3 td3 = SmallTd3::create(small_td3_options(), 7).value();
  const std::uint64_t td3_before = agent_hash(td3);
  refused(sac::rl::load_agent(dir / "sac.safetensors", td3), "mismatch: checkpoint holds a sac agent, this agent is td3");
  refused(sac::rl::load_agent(dir / "ddpg.safetensors", td3),
          "mismatch: checkpoint's agent has 1 critic(s), this agent 2 (twin_critics differs)");
  CHECK(agent_hash(td3) == td3_before);
  sac::rl::SacOptions single = small_options();
  single.twin_critics = false;
  SmallAgent single_q = SmallAgent::create(single, 7).value();
  refused(sac::rl::load_agent(dir / "sac.safetensors", single_q),
          "mismatch: checkpoint's agent has 2 critic(s), this agent 1 (twin_critics differs)");
  // A trainer's checkpoint of one kind into a trainer of the other.
  save_trained_run<SmallTd3Trainer>(dir / "td3-run.safetensors", small_td3_options(), 11, 120);
  auto agent = SmallAgent::create(small_options(), 5).value();
  sac::envs::Pendulum env, eval;
  SmallTrainer trainer(agent, env, eval, small_train());
  const std::uint64_t before = agent_hash(agent);
  refused(sac::rl::load_checkpoint(dir / "td3-run.safetensors", trainer), "mismatch: checkpoint holds a td3 agent, this agent is sac");
  CHECK(agent_hash(agent) == before);
  CHECK(trainer.steps() == 0);
  fs::remove_all(dir);
}

TEST_CASE("saved_options gives the options an agent was saved with: an agent made from them loads the file and acts the same") {
  const fs::path dir = temp_dir();
  // A single-Q SAC agent with the exact log-probability: with default options (two critics) its
  // file is refused, which is what `sac eval` did with every --single-q checkpoint.
  sac::rl::SacOptions single = small_options();
  single.twin_critics = false;
  single.policy.log_prob = sac::rl::LogProbForm::exact;
  single.gamma = 0.97;
  single.threads = 2;
  SmallAgent a = SmallAgent::create(single, 3).value();
  {
    sac::envs::Pendulum env, eval;
    auto t = small_train();
    t.total_steps = 150;
    REQUIRE(sac::rl::train(a, env, eval, t).has_value());
  }
  REQUIRE(sac::rl::save_agent(dir / "single.safetensors", a).has_value());
  SmallAgent defaults = SmallAgent::create(small_options(), 4).value();
  CHECK_FALSE(sac::rl::load_agent(dir / "single.safetensors", defaults).has_value());
  const sac::Expected<sac::rl::SacOptions> o = sac::rl::saved_options<sac::rl::SacOptions>(dir / "single.safetensors");
  REQUIRE(o.has_value());
  CHECK_FALSE(o->twin_critics);
  CHECK(o->policy.log_prob == sac::rl::LogProbForm::exact);
  CHECK(o->gamma == 0.97);
  CHECK(o->batch_size == 16);
  CHECK(o->threads == 1);
  SmallAgent b = SmallAgent::create(*o, 4).value();
  REQUIRE(sac::rl::load_agent(dir / "single.safetensors", b).has_value());
  CHECK(agent_hash(a) == agent_hash(b));
  const sac::rl::Observation<3> s(0.6f, -0.8f, 1.5f);
  CHECK(a.act(s, sac::rl::ActMode::stochastic) == b.act(s, sac::rl::ActMode::stochastic));
  // TD3's (DDPG's) and PPO's options come back the same way.
  REQUIRE(sac::rl::save_agent(dir / "ddpg.safetensors", trained_td3(2, true)).has_value());
  const sac::Expected<sac::rl::Td3Options> d = sac::rl::saved_options<sac::rl::Td3Options>(dir / "ddpg.safetensors");
  REQUIRE(d.has_value());
  CHECK(sac::rl::options_text(*d) == sac::rl::options_text(small_td3_options(true)));
  sac::rl::PpoOptions po = small_ppo_options();
  po.ent_coef = 0.01;
  REQUIRE(sac::rl::save_agent(dir / "ppo.safetensors", trained_ppo(2, po)).has_value());
  const sac::Expected<sac::rl::PpoOptions> p = sac::rl::saved_options<sac::rl::PpoOptions>(dir / "ppo.safetensors");
  REQUIRE(p.has_value());
  CHECK(p->ent_coef == 0.01);
  CHECK(p->rollout_steps == 32);
  // Another kind's options, and files without them, are refused.
  auto refused = [](const auto& r, const std::string& message) {
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().message() == message);
  };
  refused(sac::rl::saved_options<sac::rl::SacOptions>(dir / "ddpg.safetensors"), "mismatch: checkpoint holds a td3 agent, not a sac one");
  refused(sac::rl::saved_options<sac::rl::Td3Options>(dir / "ppo.safetensors"), "mismatch: checkpoint holds a ppo agent, not a td3 one");
  refused(sac::rl::saved_options<sac::rl::PpoOptions>(dir / "single.safetensors"), "mismatch: checkpoint holds a sac agent, not a ppo one");
  refused(sac::rl::saved_options<sac::rl::SacOptions>(dir / "missing.safetensors"),
          "io: cannot open " + (dir / "missing.safetensors").string() + ": No such file or directory");
  const std::vector<char> bytes = read_bytes(dir / "single.safetensors");
  write_bytes(dir / "no-options.safetensors", replaced(bytes, "\"options\":", "\"xptions\":"));
  refused(sac::rl::saved_options<sac::rl::SacOptions>(dir / "no-options.safetensors"),
          "corrupt_data: checkpoint metadata lacks the options entry");
  write_bytes(dir / "bad-options.safetensors", replaced(bytes, "twin_critics=false", "twin_critics=fals3"));
  refused(sac::rl::saved_options<sac::rl::SacOptions>(dir / "bad-options.safetensors"),
          "corrupt_data: checkpoint's options: twin_critics has a bad value 'fals3'");
  write_bytes(dir / "v9.safetensors", replaced(bytes, "\"format_version\":\"2\"", "\"format_version\":\"9\""));
  refused(sac::rl::saved_options<sac::rl::SacOptions>(dir / "v9.safetensors"),
          "unsupported: checkpoint format version 9 is not supported (this build reads versions 1 and 2)");
  fs::remove_all(dir);
}

TEST_CASE("a version 1 file (SAC only, before the agent and critics entries) still loads; a version 2 file without them is corrupt") {
  const fs::path dir = temp_dir();
  SmallAgent a = trained_agent(6);
  REQUIRE(sac::rl::save_agent(dir / "v2.safetensors", a).has_value());
  const std::vector<char> v2 = read_bytes(dir / "v2.safetensors");
  const std::vector<char> unnamed = replaced(replaced(v2, "\"agent\":\"sac\"", "\"xgent\":\"sac\""), "\"critics\":", "\"xritics\":");
  write_bytes(dir / "v1.safetensors", replaced(unnamed, "\"format_version\":\"2\"", "\"format_version\":\"1\""));
  SmallAgent b = SmallAgent::create(small_options(), 8).value();
  REQUIRE(sac::rl::load_agent(dir / "v1.safetensors", b).has_value());
  CHECK(agent_hash(a) == agent_hash(b));
  write_bytes(dir / "unnamed.safetensors", unnamed);
  SmallAgent c = SmallAgent::create(small_options(), 8).value();
  const std::uint64_t before = agent_hash(c);
  const auto r = sac::rl::load_agent(dir / "unnamed.safetensors", c);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().message() == "corrupt_data: checkpoint metadata lacks the agent or critics entry");
  CHECK(agent_hash(c) == before);
  fs::remove_all(dir);
}

TEST_CASE("the file is safetensors: header length, JSON header, PyTorch-layout tensors") {
  const fs::path dir = temp_dir();
  SmallAgent a = trained_agent(2);
  REQUIRE(sac::rl::save_agent(dir / "a.safetensors", a).has_value());
  const std::vector<char> bytes = read_bytes(dir / "a.safetensors");
  std::uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  REQUIRE(n % 8 == 0);
  const std::string header(bytes.data() + 8, n);
  CHECK(header.find("\"policy.l0.weight\":{\"dtype\":\"F32\",\"shape\":[16,3]") != std::string::npos);
  CHECK(header.find("\"format_version\":\"2\"") != std::string::npos);
  CHECK(header.find("\"agent\":\"sac\"") != std::string::npos);
  CHECK(header.find("\"critics\":\"2\"") != std::string::npos);
  auto f = sac::TensorFile::read(dir / "a.safetensors").value();
  auto w = f.tensor("policy.l0.weight", sac::Dtype::f32, {16, 3}).value();
  float first = 0;
  std::memcpy(&first, w.data(), 4);
  CHECK(first == a.policy().network().weight<0>()(0, 0));  // row-major [out, in], as torch.nn.Linear.weight
  fs::remove_all(dir);
}

TEST_CASE("a bad checkpoint is a clear error and changes nothing") {
  const fs::path dir = temp_dir();
  SmallAgent a = trained_agent(3);
  const fs::path good = dir / "good.safetensors";
  REQUIRE(sac::rl::save_agent(good, a).has_value());
  const std::vector<char> bytes = read_bytes(good);

  SmallAgent target = SmallAgent::create(small_options(), 7).value();
  const std::uint64_t before = agent_hash(target);
  auto expect_error = [&](const fs::path& p, sac::ErrorCode code, const std::string& words) {
    const auto r = sac::rl::load_agent(p, target);
    REQUIRE_FALSE(r.has_value());
    CAPTURE(r.error().message());
    CHECK(r.error().code == code);
    CHECK(r.error().detail.find(words) != std::string::npos);
    CHECK(agent_hash(target) == before);
  };

  SUBCASE("missing file") { expect_error(dir / "nope", sac::ErrorCode::io, "cannot open"); }
  SUBCASE("a directory, a device") {
    // A directory opened as a stream and then threw out of the read (std::terminate in `sac eval`).
    fs::create_directories(dir / "a-dir");
    expect_error(dir / "a-dir", sac::ErrorCode::io, "a-dir: a directory");
    if (fs::exists("/dev/zero")) expect_error("/dev/zero", sac::ErrorCode::io, "not a regular file");  // read without end before
  }
  SUBCASE("truncated") {
    for (std::size_t keep : {std::size_t(3), std::size_t(100), bytes.size() - 10}) {
      write_bytes(dir / "t", std::vector<char>(bytes.begin(), bytes.begin() + std::ptrdiff_t(keep)));
      expect_error(dir / "t", sac::ErrorCode::corrupt_data, "truncated");
    }
  }
  SUBCASE("bad checksum") {
    std::vector<char> flipped = bytes;
    flipped[flipped.size() - 5] ^= 0x40;
    write_bytes(dir / "c", flipped);
    expect_error(dir / "c", sac::ErrorCode::corrupt_data, "checksum");
  }
  SUBCASE("wrong sizes: a Pendulum agent into a Reacher-sized agent") {
    auto reacher = sac::rl::Agent<10, 2, Hidden<16, 16>>::create(small_options(), 0).value();
    const std::uint64_t h = sac::nn::hash_bits(reacher.policy().network().parameters());
    const auto r = sac::rl::load_agent(good, reacher);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == sac::ErrorCode::mismatch);
    CHECK(r.error().detail.find("state size 3") != std::string::npos);
    CHECK(sac::nn::hash_bits(reacher.policy().network().parameters()) == h);
  }
  SUBCASE("wrong hidden sizes") {
    auto wide = sac::rl::Agent<3, 1, Hidden<32, 32>>::create(small_options(), 0).value();
    CHECK_FALSE(sac::rl::load_agent(good, wide).has_value());
  }
  SUBCASE("wrong dtype") {
    sac::TensorWriter w;
    w.metadata("format", "sac.checkpoint");
    w.metadata("format_version", "1");
    w.metadata("state_size", "3");
    w.metadata("action_size", "1");
    w.metadata("hidden", "16,16");
    w.metadata("scalar", "F32");
    const std::vector<double> weights(48, 0.5);
    w.add("policy.l0.weight", sac::Dtype::f64, {16, 3}, std::span<const double>(weights));
    REQUIRE(w.write_atomic(dir / "d").has_value());
    expect_error(dir / "d", sac::ErrorCode::mismatch, "dtype F64, expected F32");
  }
  SUBCASE("a shape whose byte count wraps a size_t") {
    // 2^62 x 4 floats are 2^66 bytes, 0 once wrapped: the empty byte range matched that before.
    // (TensorWriter refuses to write such a tensor: the bytes are written by hand.)
    const std::string header =
        R"({"__metadata__":{"format":"sac.checkpoint"},"policy.l0.weight":{"dtype":"F32","shape":[4611686018427387904,4],"data_offsets":[0,0]}})";
    std::vector<char> file(8, '\0');
    file[0] = char(header.size());
    file.insert(file.end(), header.begin(), header.end());
    write_bytes(dir / "w", file);
    expect_error(dir / "w", sac::ErrorCode::corrupt_data, "policy.l0.weight: shape larger than the file");
  }
  SUBCASE("unknown version") {
    sac::TensorWriter w;
    w.metadata("format", "sac.checkpoint");
    w.metadata("format_version", "99");
    REQUIRE(w.write_atomic(dir / "v").has_value());
    expect_error(dir / "v", sac::ErrorCode::unsupported, "version 99");
  }
  SUBCASE("an escape with a bad hex digit") {
    // The JSON reader took the last digit of a \u escape without checking it ('G' as 99), so
    // this header read as metadata "k" = "c" and failed later, for want of a checksum.
    const std::string header = R"({"__metadata__":{"k":"\u000G"}})";
    std::vector<char> file(8, '\0');
    file[0] = char(header.size());
    file.insert(file.end(), header.begin(), header.end());
    write_bytes(dir / "u", file);
    expect_error(dir / "u", sac::ErrorCode::corrupt_data, "bad header: metadata values must be strings");
  }
  SUBCASE("not JSON") {
    std::vector<char> junk = bytes;
    junk[8] = 'x';  // the header's opening brace
    write_bytes(dir / "j", junk);
    expect_error(dir / "j", sac::ErrorCode::corrupt_data, "bad header");
  }
  fs::remove_all(dir);
}

TEST_CASE("each header byte changed, and each cut through the header, is refused and changes nothing, or changes only text a load does not read") {
  // A sweep in place of a fuzzer; under AddressSanitizer it is the reader's memory test. Its 114,000
  // files go to memory where /dev/shm is (7 s there on this machine; 95,000 took 16 s on its disk).
  const fs::path dir = temp_dir();
  const fs::path sweep_file = (fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : dir) /
                              ("sac-ckpt-sweep-" + std::to_string(::getpid()) + ".safetensors");
  SUBCASE("load_agent") {
    REQUIRE(sac::rl::save_agent(dir / "good.safetensors", trained_agent(8)).has_value());
    SmallAgent target = SmallAgent::create(small_options(), 9).value();
    const std::uint64_t before = agent_hash(target);
    sweep_header(read_bytes(dir / "good.safetensors"), sweep_file, {"options"}, [&](const fs::path& p) {
      const auto r = sac::rl::load_agent(p, target);
      if (r.has_value()) target = SmallAgent::create(small_options(), 9).value();  // back to the state a refused load must keep
      return std::pair{r, agent_hash(target) == before};
    });
  }
  SUBCASE("load_checkpoint") {
    save_trained_run<SmallTrainer>(dir / "good.safetensors", small_options(), 11, 150);
    auto agent = SmallAgent::create(small_options(), 5).value();
    sac::envs::Pendulum env, eval;
    SmallTrainer trainer(agent, env, eval, small_train());
    REQUIRE(sac::rl::save_checkpoint(dir / "start.safetensors", trainer).has_value());
    const std::uint64_t before = agent_hash(agent);
    const std::vector<double> env_before = env.save_state();
    sweep_header(read_bytes(dir / "good.safetensors"), sweep_file, {"options", "resume"}, [&](const fs::path& p) {
      const auto r = sac::rl::load_checkpoint(p, trainer);
      if (r.has_value()) REQUIRE(sac::rl::load_checkpoint(dir / "start.safetensors", trainer).has_value());
      return std::pair{r, agent_hash(agent) == before && trainer.steps() == 0 && trainer.buffer().size() == 0 && env.save_state() == env_before};
    });
  }
  fs::remove(sweep_file);
  fs::remove_all(dir);
}

TEST_CASE("a failed save leaves the previous checkpoint intact") {
  const fs::path dir = temp_dir();
  SmallAgent a = trained_agent(4);
  const fs::path path = dir / "last.safetensors";
  REQUIRE(sac::rl::save_agent(path, a).has_value());
  const std::vector<char> good = read_bytes(path);
  // Make the temporary file impossible to create: a directory stands where it would go.
  fs::create_directories(path.string() + ".tmp-" + std::to_string(::getpid()));
  SmallAgent b = trained_agent(5);
  const auto r = sac::rl::save_agent(path, b);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code == sac::ErrorCode::io);
  CHECK(read_bytes(path) == good);
  fs::remove_all(dir);
}

TEST_CASE("save_checkpoint's extra metadata keeps its keys, and one of the checkpoint's own is refused, the file left as it was") {
  const fs::path dir = temp_dir();
  auto agent = SmallAgent::create(small_options(), 12).value();
  sac::envs::Pendulum env, eval;
  SmallTrainer trainer(agent, env, eval, small_train());
  REQUIRE(trainer.run(150).has_value());
  const fs::path path = dir / "run.safetensors";
  REQUIRE(sac::rl::save_checkpoint(path, trainer, true, {{"env", "pendulum"}, {"note", "a \"quoted\" run\n"}}).has_value());
  {
    const auto f = sac::TensorFile::read(path);
    REQUIRE(f.has_value());
    REQUIRE(f->metadata("env") != nullptr);
    CHECK(*f->metadata("env") == "pendulum");
    REQUIRE(f->metadata("note") != nullptr);
    CHECK(*f->metadata("note") == "a \"quoted\" run\n");
  }
  const std::vector<char> good = read_bytes(path);
  // Each replaced the checkpoint's value before ("options" with the caller's) or lost the caller's.
  for (const char* key : {"format", "format_version", "agent", "critics", "state_size", "action_size", "hidden", "scalar", "options",
                          "resume", "checksum_fnv1a64"}) {
    CAPTURE(key);
    const auto r = sac::rl::save_checkpoint(path, trainer, true, {{key, "mine"}});
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == sac::ErrorCode::invalid_options);
    CHECK(r.error().detail.find(std::string("\"") + key + "\" is one of the checkpoint's own") != std::string::npos);
    CHECK(read_bytes(path) == good);
  }
  auto c = SmallAgent::create(small_options(), 99).value();
  sac::envs::Pendulum env_c, eval_c;
  SmallTrainer tc(c, env_c, eval_c, small_train());
  CHECK(sac::rl::load_checkpoint(path, tc).has_value());
  fs::remove_all(dir);
}

TEST_CASE("an agent holding NaN or Inf (it diverged) is not saved, and the last checkpoint stays") {
  const fs::path dir = temp_dir();
  auto agent = SmallAgent::create(small_options(), 12).value();
  sac::envs::Pendulum env, eval;
  SmallTrainer trainer(agent, env, eval, small_train());
  REQUIRE(trainer.run(150).has_value());
  const fs::path agent_file = dir / "agent.safetensors", trainer_file = dir / "trainer.safetensors";
  REQUIRE(sac::rl::save_agent(agent_file, agent).has_value());
  REQUIRE(sac::rl::save_checkpoint(trainer_file, trainer).has_value());
  const std::vector<char> agent_bytes = read_bytes(agent_file), trainer_bytes = read_bytes(trainer_file);
  auto refused = [&](const std::string& message) {
    const auto a = sac::rl::save_agent(agent_file, agent);
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().message() == message);
    const auto t = sac::rl::save_checkpoint(trainer_file, trainer);
    REQUIRE_FALSE(t.has_value());
    CHECK(t.error().message() == message);
    CHECK(read_bytes(agent_file) == agent_bytes);
    CHECK(read_bytes(trainer_file) == trainer_bytes);
  };
  float& w = agent.target_critic().q1_network().parameters()[7];
  const float kept = w;
  w = std::numeric_limits<float>::quiet_NaN();
  refused("non_finite: the agent's target.q1.l0.weight holds NaN or Inf: nothing written");
  w = kept;
  float& v = agent.critic_optimizer().second_moments()[3];
  const float kept_v = v;
  v = -1.0f;
  refused("non_finite: the agent's optim.critic.exp_avg_sq holds NaN, Inf or a negative value: nothing written");
  v = kept_v;
  CHECK(sac::rl::save_agent(agent_file, agent).has_value());  // finite again, so saved
  CHECK(read_bytes(agent_file) == agent_bytes);
  // TD3's the same way.
  SmallTd3 td3 = trained_td3(3);
  REQUIRE(sac::rl::save_agent(agent_file, td3).has_value());
  const std::vector<char> td3_bytes = read_bytes(agent_file);
  float& t = td3.target_actor().parameters()[2];
  const float kept_t = t;
  t = std::numeric_limits<float>::infinity();
  const auto r = sac::rl::save_agent(agent_file, td3);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().message() == "non_finite: the agent's target.actor.l0.weight holds NaN or Inf: nothing written");
  CHECK(read_bytes(agent_file) == td3_bytes);
  t = kept_t;
  fs::remove_all(dir);
}

TEST_CASE("a checkpoint whose values are impossible is corrupt data, even with a good checksum, and changes nothing") {
  const fs::path dir = temp_dir();
  save_trained_run<SmallTrainer>(dir / "mid.safetensors", small_options(), 11, 250);
  const std::vector<char> bytes = read_bytes(dir / "mid.safetensors");
  auto agent = SmallAgent::create(small_options(), 5).value();
  sac::envs::Pendulum env, eval;
  SmallTrainer trainer(agent, env, eval, small_train());
  const std::uint64_t before = agent_hash(agent);
  auto refused = [&](const std::vector<char>& file, const std::string& words) {
    write_bytes(dir / "bad.safetensors", file);
    const auto r = sac::rl::load_checkpoint(dir / "bad.safetensors", trainer);
    REQUIRE_FALSE(r.has_value());
    CAPTURE(r.error().message());
    CHECK(r.error().code == sac::ErrorCode::corrupt_data);
    CHECK(r.error().detail.find(words) != std::string::npos);
    CHECK(agent_hash(agent) == before);
    CHECK(trainer.steps() == 0);
  };
  // A patched but possible value loads: the checksum the patch recomputes is right, so each file
  // below is refused for its value alone.
  write_bytes(dir / "good.safetensors", with_value(bytes, "loop.episode", 0.0));
  {
    auto other = SmallAgent::create(small_options(), 6).value();
    SmallTrainer t(other, env, eval, small_train());
    CHECK(sac::rl::load_checkpoint(dir / "good.safetensors", t).has_value());
  }
  // A length of 1e300 steps, converted to int, was undefined behaviour.
  struct Episode {
    double episode_return, length;
  };
  {
    // An episode of three billion steps (a task without end) is past int's range but possible.
    write_bytes(dir / "long.safetensors", with_value(bytes, "loop.episode", Episode{-10.0, 3e9}));
    auto other = SmallAgent::create(small_options(), 6).value();
    SmallTrainer t(other, env, eval, small_train());
    REQUIRE(sac::rl::load_checkpoint(dir / "long.safetensors", t).has_value());
    CHECK(t.loop_state().episode_length == 3'000'000'000LL);
  }
  refused(with_value(bytes, "loop.episode", Episode{-10.0, 1e300}), "episode in progress");
  refused(with_value(bytes, "loop.episode", Episode{-10.0, 2.5}), "episode in progress");
  refused(with_value(bytes, "loop.episode", Episode{std::nan(""), 3.0}), "episode in progress");
  refused(with_value(bytes, "rng.sampling", std::array<std::uint64_t, 4>{}), "all-zero generator state");
  refused(with_value(bytes, "log_alpha", std::numeric_limits<float>::infinity()), "log_alpha is not finite");
  // NaN or Inf anywhere in the agent or the buffer: no trainer holds one, and resuming from it
  // would train on it (a negative second moment makes Adam's step NaN).
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  refused(with_value(bytes, "policy.l0.weight", nan), "checkpoint's policy.l0.weight holds NaN or Inf");
  refused(with_value(bytes, "target.q2.l2.bias", -inf), "checkpoint's target.q2.l2.bias holds NaN or Inf");
  refused(with_value(bytes, "optim.critic.exp_avg", inf), "checkpoint's optim.critic.exp_avg holds NaN or Inf");
  refused(with_value(bytes, "optim.actor.exp_avg_sq", -1e-3f), "checkpoint's optim.actor.exp_avg_sq holds NaN, Inf or a negative value");
  refused(with_value(bytes, "loop.observation", nan), "checkpoint's loop.observation holds NaN or Inf");
  refused(with_value(bytes, "replay.rewards", nan), "checkpoint's replay.rewards holds NaN or Inf");
  refused(with_value(bytes, "replay.next_states", inf), "checkpoint's replay.next_states holds NaN or Inf");
  refused(with_value(bytes, "replay.terminated", std::uint8_t{2}), "checkpoint's replay.terminated holds a flag other than 0 or 1");
  {
    // load_agent reads the same agent tensors.
    write_bytes(dir / "bad.safetensors", with_value(bytes, "critic.q1.l1.weight", nan));
    const auto r = sac::rl::load_agent(dir / "bad.safetensors", agent);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().message() == "corrupt_data: checkpoint's critic.q1.l1.weight holds NaN or Inf");
    CHECK(agent_hash(agent) == before);
  }
  {
    // The buffer's tensors without replay.info (its name changed in the header; the checksum covers
    // the data only): resuming from it with an empty buffer would drop them unsaid.
    std::vector<char> renamed = bytes;
    const std::string from = "\"replay.info\"", to = "\"replay.infx\"";
    const auto at = std::search(renamed.begin(), renamed.end(), from.begin(), from.end());
    REQUIRE(at != renamed.end());
    std::copy(to.begin(), to.end(), at);
    refused(renamed, "checkpoint holds replay.states but no replay.info");
  }
  fs::remove_all(dir);
}

TEST_CASE("resuming on a task whose state is not saved checks the new episode's first observation, and a NaN one changes nothing") {
  using Task = sac::test::Faulty<sac::test::TargetBandit>;
  using Bandit = sac::rl::Agent<2, 1, Hidden<16, 16>>;
  using BanditTrainer = sac::rl::Trainer<Task, 2, 1, Hidden<16, 16>>;
  const fs::path dir = temp_dir();
  save_trained_run<BanditTrainer>(dir / "bandit.safetensors", small_options(), 1, 150);
  auto agent = Bandit::create(small_options(), 2).value();
  Task env, eval;
  env.fault = sac::test::Fault::reset;
  env.at = -1;  // the first reset
  env.value = std::numeric_limits<double>::quiet_NaN();
  BanditTrainer trainer(agent, env, eval, small_train());
  const std::uint64_t before = sac::nn::hash_bits(agent.policy().network().parameters());
  const auto r = sac::rl::load_checkpoint(dir / "bandit.safetensors", trainer);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().message() == "non_finite: the task's reset observation[0] is NaN (the trainer is unchanged; the task was reset)");
  CHECK(sac::nn::hash_bits(agent.policy().network().parameters()) == before);
  CHECK(trainer.steps() == 0);
  CHECK(trainer.buffer().size() == 0);
  // The fault fired once: the next load starts the new episode and goes on.
  REQUIRE(sac::rl::load_checkpoint(dir / "bandit.safetensors", trainer).has_value());
  CHECK(trainer.steps() == 150);
  CHECK(trainer.loop_state().observation.allFinite());
  REQUIRE(trainer.run(200).has_value());
  fs::remove_all(dir);
}

TEST_CASE("TD3 and DDPG resume is exact: N steps, save, load into fresh objects, M more == N + M without stopping") {
  const fs::path dir = temp_dir();
  for (bool ddpg : {false, true}) {
    CAPTURE(ddpg);
    auto agent_a = SmallTd3::create(small_td3_options(ddpg), 11).value();
    sac::envs::Pendulum env_a, eval_a;
    sac::rl::TrainOptions every_update = small_train();
    every_update.log_interval = 1;
    SmallTd3Trainer ta(agent_a, env_a, eval_a, every_update);
    std::vector<double> returns_a, losses_a;
    sac::rl::TrainCallbacks rec_a;
    rec_a.on_episode = [&](const sac::rl::EpisodeRecord& e) { returns_a.push_back(e.episode_return); };
    rec_a.on_update = [&](long long, const sac::rl::UpdateStats& s) { losses_a.push_back(s.actor_loss); };
    REQUIRE(ta.run(700, rec_a).has_value());

    // Stopped at step 350: 250 updates, even, so TD3's first update after the resume (the 251st)
    // is critic-only and reports the actor loss saved in the file.
    std::vector<double> returns_b, losses_b;
    sac::rl::TrainCallbacks rec_b;
    rec_b.on_episode = [&](const sac::rl::EpisodeRecord& e) { returns_b.push_back(e.episode_return); };
    rec_b.on_update = [&](long long, const sac::rl::UpdateStats& s) { losses_b.push_back(s.actor_loss); };
    {
      auto agent_b = SmallTd3::create(small_td3_options(ddpg), 11).value();
      sac::envs::Pendulum env_b, eval_b;
      SmallTd3Trainer tb(agent_b, env_b, eval_b, every_update);
      REQUIRE(tb.run(350, rec_b).has_value());
      REQUIRE(agent_b.updates() == 250);
      REQUIRE(sac::rl::save_checkpoint(dir / "mid.safetensors", tb).has_value());
    }
    auto agent_c = SmallTd3::create(small_td3_options(ddpg), 12345).value();
    sac::envs::Pendulum env_c, eval_c;
    SmallTd3Trainer tc(agent_c, env_c, eval_c, every_update);
    REQUIRE(sac::rl::load_checkpoint(dir / "mid.safetensors", tc).has_value());
    CHECK(tc.steps() == 350);
    REQUIRE(tc.run(700, rec_b).has_value());
    CHECK(agent_hash(agent_a) == agent_hash(agent_c));
    CHECK(sac::nn::bitwise_equal(ta.buffer().raw_states(), tc.buffer().raw_states()));
    CHECK(returns_a == returns_b);
    CHECK(losses_a == losses_b);
    CHECK(ta.updates() == tc.updates());
  }
  fs::remove_all(dir);
}

TEST_CASE("a Trainer an exception left half way is not saved; a checkpoint loaded into it makes it whole, in the bits of the run") {
  const fs::path dir = temp_dir();
  auto agent_a = SmallAgent::create(small_options(), 11).value();
  sac::envs::Pendulum env_a, eval_a;
  SmallTrainer ta(agent_a, env_a, eval_a, small_train());
  REQUIRE(ta.run(700).has_value());

  auto agent_b = SmallAgent::create(small_options(), 11).value();
  sac::envs::Pendulum env_b, eval_b;
  SmallTrainer tb(agent_b, env_b, eval_b, small_train());
  REQUIRE(tb.run(350).has_value());
  const fs::path mid = dir / "mid.safetensors";
  REQUIRE(sac::rl::save_checkpoint(mid, tb).has_value());
  const std::vector<char> saved = read_bytes(mid);
  sac::rl::TrainCallbacks throwing;
  throwing.on_episode = [](const sac::rl::EpisodeRecord& e) {
    if (e.step == 400) throw std::runtime_error("the callback failed");
  };
  CHECK_THROWS_AS((void)tb.run(700, throwing), std::runtime_error);
  REQUIRE(tb.torn_step() == std::optional<long long>(399));
  // Its state is not a run's (step 399 stored, its episode counted, the task not reset): no file of it.
  const auto refused = sac::rl::save_checkpoint(mid, tb);
  REQUIRE_FALSE(refused.has_value());
  CHECK(refused.error().message() == "invalid_state: save_checkpoint: training step 399 was left half done by an exception (from a "
                                     "callback or the task): load a checkpoint into this Trainer, or make a new one: nothing written");
  CHECK(read_bytes(mid) == saved);
  REQUIRE(sac::rl::load_checkpoint(mid, tb).has_value());
  CHECK_FALSE(tb.torn_step().has_value());
  CHECK(tb.steps() == 350);
  REQUIRE(tb.run(700).has_value());
  CHECK(agent_hash(agent_b) == agent_hash(agent_a));
  CHECK(tb.updates() == ta.updates());
  CHECK(sac::nn::bitwise_equal(ta.buffer().raw_states(), tb.buffer().raw_states()));
  fs::remove_all(dir);
}

TEST_CASE("resume is exact: N steps, save, load into fresh objects, M more == N + M without stopping") {
  const fs::path dir = temp_dir();
  for (bool with_buffer : {true, false}) {
    // Uninterrupted run.
    auto agent_a = SmallAgent::create(small_options(), 11).value();
    sac::envs::Pendulum env_a, eval_a;
    SmallTrainer ta(agent_a, env_a, eval_a, small_train());
    std::vector<double> returns_a;
    sac::rl::TrainCallbacks rec_a;
    rec_a.on_episode = [&](const sac::rl::EpisodeRecord& e) { returns_a.push_back(e.episode_return); };
    REQUIRE(ta.run(700, rec_a).has_value());

    // Interrupted at step 350 (mid-episode, after the ring wrapped? capacity 500: not yet).
    std::vector<double> returns_b;
    sac::rl::TrainCallbacks rec_b;
    rec_b.on_episode = [&](const sac::rl::EpisodeRecord& e) { returns_b.push_back(e.episode_return); };
    {
      auto agent_b = SmallAgent::create(small_options(), 11).value();
      sac::envs::Pendulum env_b, eval_b;
      SmallTrainer tb(agent_b, env_b, eval_b, small_train());
      REQUIRE(tb.run(350, rec_b).has_value());
      REQUIRE(sac::rl::save_checkpoint(dir / "mid.safetensors", tb, with_buffer).has_value());
    }
    auto agent_c = SmallAgent::create(small_options(), 12345).value();  // another seed: everything must come from the file
    sac::envs::Pendulum env_c, eval_c;
    SmallTrainer tc(agent_c, env_c, eval_c, small_train());
    REQUIRE(sac::rl::load_checkpoint(dir / "mid.safetensors", tc).has_value());
    CHECK(tc.steps() == 350);
    REQUIRE(tc.run(700, rec_b).has_value());
    CAPTURE(with_buffer);
    if (with_buffer) {
      CHECK(agent_hash(agent_a) == agent_hash(agent_c));
      CHECK(sac::nn::bitwise_equal(ta.buffer().raw_states(), tc.buffer().raw_states()));
      CHECK(returns_a == returns_b);  // the learning curve too
      CHECK(ta.updates() == tc.updates());
    } else {
      CHECK(agent_hash(agent_a) != agent_hash(agent_c));  // an empty buffer changes what follows
      CHECK(tc.buffer().size() > 0);
      // Into a trainer that holds transitions of its own: they go, as the file has none.
      REQUIRE(tc.buffer().size() > 0);
      REQUIRE(sac::rl::load_checkpoint(dir / "mid.safetensors", tc).has_value());
      CHECK(tc.buffer().size() == 0);
      CHECK(tc.buffer().next_index() == 0);
      CHECK(tc.steps() == 350);
    }
  }
  fs::remove_all(dir);
}

}  // namespace checkpoint_test
