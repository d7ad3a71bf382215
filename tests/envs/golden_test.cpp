// Golden trajectories: for each task, fixed seeds and a fixed action sequence, 200 steps, stored
// as hexfloats in tests/envs/golden/. A mismatch names the first step that differs. Regenerate
// (after an intended change only) with SAC_UPDATE_GOLDEN=1.
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

import sac.envs.box2d;

namespace {

// One line per step: the observation, the reward, terminated and truncated, in hexfloat.
template <class Env>
std::vector<std::string> trajectory(Env& env, std::uint64_t seed, int steps) {
  std::vector<std::string> lines;
  sac::Rng actions(seed + 1000);
  std::uint64_t episode = 0;
  auto obs = env.reset(seed);
  for (int t = 0; t < steps; ++t) {
    typename Env::ActionType a;
    const auto lo = env.action_low(), hi = env.action_high();
    for (int j = 0; j < Env::action_size; ++j) a[j] = actions.uniform(lo[j] * 1.2f, hi[j] * 1.2f);  // some clip
    const auto s = env.step(a).value();
    std::string line;
    char buf[64];
    for (int j = 0; j < Env::observation_size; ++j) {
      std::snprintf(buf, sizeof buf, "%a ", double(s.observation[j]));
      line += buf;
    }
    std::snprintf(buf, sizeof buf, "%a %d %d", s.reward, int(s.terminated), int(s.truncated));
    line += buf;
    lines.push_back(line);
    obs = s.observation;
    if (s.terminated || s.truncated) obs = env.reset(seed + 1 + episode++);
  }
  (void)obs;
  return lines;
}

template <class Env>
void check_golden(const std::string& name, std::uint64_t seed) {
  Env env;
  const std::vector<std::string> got = trajectory(env, seed, 200);
  Env twin;
  CHECK(trajectory(twin, seed, 200) == got);  // twin runs side by side agree
  Env other;
  CHECK(trajectory(other, seed + 1, 200) != got);  // and another seed differs

  const std::string path = std::string(SAC_GOLDEN_DIR) + "/" + name + "-seed" + std::to_string(seed) + ".txt";
  if (std::getenv("SAC_UPDATE_GOLDEN") != nullptr) {
    std::ofstream out(path);
    for (const std::string& l : got) out << l << '\n';
    MESSAGE("wrote " << path);
    return;
  }
  std::ifstream in(path);
  REQUIRE_MESSAGE(in.good(), "missing golden file " << path << " (SAC_UPDATE_GOLDEN=1 writes it)");
  std::vector<std::string> want;
  for (std::string l; std::getline(in, l);) want.push_back(l);
  REQUIRE(want.size() == got.size());
  for (std::size_t t = 0; t < got.size(); ++t) {
    if (got[t] != want[t]) {
      FAIL_CHECK(name << ": first difference at step " << t << "\n  golden: " << want[t] << "\n  now:    " << got[t]);
      return;
    }
  }
}
}  // namespace

TEST_CASE("golden trajectories: Pendulum") {
  check_golden<sac::envs::Pendulum>("pendulum", 0);
  check_golden<sac::envs::Pendulum>("pendulum", 42);
}
TEST_CASE("golden trajectories: PointReach") { check_golden<sac::envs::PointReach>("point_reach", 0); }
TEST_CASE("golden trajectories: Box2dPendulum") { check_golden<sac::envs::Box2dPendulum>("box2d_pendulum", 0); }
TEST_CASE("golden trajectories: Box2dReacher") { check_golden<sac::envs::Box2dReacher>("box2d_reacher", 0); }
