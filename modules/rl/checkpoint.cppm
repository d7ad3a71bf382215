// Checkpoints in the safetensors layout: everything an agent (SAC's Agent, Td3Agent for TD3 and
// DDPG, PpoAgent) and, optionally, the off-policy training loop need to continue exactly. Tensors
// are named like a PyTorch state dict ("policy.l0.weight" is [out, in]); the metadata holds the
// format version, the kind of agent, the sizes, the options and a checksum.
// Loading checks every name, dtype and shape before it changes anything: a failed load leaves the
// agent and the trainer as they were.
module;
#include <cstddef>
#include <array>
#include <cstdint>
#include <cmath>
#include <limits>
#include <cstdio>
#include <cstring>
#include <type_traits>
#include <utility>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

export module sac.rl:checkpoint;

import sac.core;
import sac.nn;
import :environment;
import :options;
import :replay_buffer;
import :agent;
import :td3;
import :wrappers;
import :ppo;
import :train;
import :options_text;

export namespace sac::rl {

/// The checkpoint format version this build writes. It reads it and version 1, which held SAC
/// agents only and named no agent kind.
inline constexpr int checkpoint_version = 2;

namespace detail {
template <class H>
struct HiddenText;
template <int... H>
struct HiddenText<nn::Hidden<H...>> {
  static std::string text() {
    std::string s;
    ((s += (s.empty() ? "" : ",") + std::to_string(H)), ...);
    return s;
  }
};

// Whether an agent type is SAC's float32 Agent, a float32 Td3Agent (TD3 or DDPG) or a float32
// PpoAgent: the three kinds a checkpoint holds.
template <class T>
inline constexpr bool is_sac_agent = false;
template <int S, int A, class H>
inline constexpr bool is_sac_agent<Agent<S, A, H>> = true;
template <class T>
inline constexpr bool is_td3_agent = false;
template <int S, int A, class H>
inline constexpr bool is_td3_agent<Td3Agent<S, A, H>> = true;
template <class T>
inline constexpr bool is_ppo_agent = false;
template <int S, int A, class H>
inline constexpr bool is_ppo_agent<PpoAgent<S, A, H>> = true;
template <class T>
concept CheckpointAgent = is_sac_agent<T> || is_td3_agent<T> || is_ppo_agent<T>;
// The "agent" metadata entry of the checkpoints of the agents that an options struct makes.
template <class O>
constexpr const char* options_kind() {
  return std::is_same_v<O, Td3Options> ? "td3" : (std::is_same_v<O, PpoOptions> ? "ppo" : "sac");
}
// The "agent" metadata entry of an agent type's checkpoints: its options' kind.
template <class AgentT>
constexpr const char* agent_kind() {
  return options_kind<std::remove_cvref_t<decltype(std::declval<const AgentT&>().options())>>();
}
// The "critics" metadata entry: Q networks in use (SAC, TD3), or PPO's one value function.
template <class AgentT>
std::string critic_count(const AgentT& agent) {
  if constexpr (is_ppo_agent<AgentT>) {
    return "1";
  } else {
    return agent.critic().twin() ? "2" : "1";
  }
}

template <class T>
constexpr Dtype dtype_of() {
  if constexpr (std::is_same_v<std::remove_const_t<T>, float>) return Dtype::f32;
  else if constexpr (std::is_same_v<std::remove_const_t<T>, double>) return Dtype::f64;
  else if constexpr (std::is_same_v<std::remove_const_t<T>, std::int64_t>) return Dtype::i64;
  else if constexpr (std::is_same_v<std::remove_const_t<T>, std::uint64_t>) return Dtype::u64;
  else return Dtype::u8;
}

// Calls f(name, shape, span) for each layer's weight [out, in] and bias [out] of a network.
template <class Net, class Params, class F>
void for_each_layer(const std::string& prefix, Params params, F&& f) {
  for (std::size_t l = 0; l < Net::layer_count; ++l) {
    const auto in = std::size_t(Net::layer_inputs[l]), out = std::size_t(Net::layer_outputs[l]);
    const std::string name = prefix + ".l" + std::to_string(l);
    f(name + ".weight", std::vector<std::int64_t>{std::int64_t(out), std::int64_t(in)}, params.subspan(Net::offsets[l], out * in));
    f(name + ".bias", std::vector<std::int64_t>{std::int64_t(out)}, params.subspan(Net::offsets[l] + out * in, out));
  }
}

// Every float tensor of an agent, for saving (const agent) and loading (mutable agent) alike:
// SAC's policy, or TD3's actor and target actor; the critics and their targets (Q2 too in
// single-Q mode, where it stays as initialised); the optimisers' moments. PPO's: mu, log sigma,
// V and the one optimiser's moments.
template <class AgentT, class F>
void for_each_agent_tensor(AgentT& agent, F&& f) {
  const auto vec = [](std::size_t n) { return std::vector<std::int64_t>{std::int64_t(n)}; };
  if constexpr (is_ppo_agent<std::remove_const_t<AgentT>>) {
    using Ppo = std::remove_const_t<AgentT>;
    for_each_layer<typename Ppo::Actor>("actor", agent.actor().parameters(), f);
    f("log_std", vec(std::size_t(Ppo::action_size)), agent.log_std());
    for_each_layer<typename Ppo::Critic>("critic", agent.critic().parameters(), f);
    f("optim.exp_avg", vec(agent.optimizer().size()), agent.optimizer().first_moments());
    f("optim.exp_avg_sq", vec(agent.optimizer().size()), agent.optimizer().second_moments());
  } else {
    using QNet = typename std::remove_const_t<AgentT>::Critic::Network;
    if constexpr (is_td3_agent<std::remove_const_t<AgentT>>) {
      using ActorNet = typename std::remove_const_t<AgentT>::Actor;
      for_each_layer<ActorNet>("actor", agent.actor().parameters(), f);
      for_each_layer<ActorNet>("target.actor", agent.target_actor().parameters(), f);
    } else {
      for_each_layer<typename std::remove_const_t<AgentT>::Policy::Network>("policy", agent.policy().network().parameters(), f);
    }
    for_each_layer<QNet>("critic.q1", agent.critic().q1_network().parameters(), f);
    for_each_layer<QNet>("critic.q2", agent.critic().q2_network().parameters(), f);
    for_each_layer<QNet>("target.q1", agent.target_critic().q1_network().parameters(), f);
    for_each_layer<QNet>("target.q2", agent.target_critic().q2_network().parameters(), f);
    f("optim.actor.exp_avg", vec(agent.actor_optimizer().size()), agent.actor_optimizer().first_moments());
    f("optim.actor.exp_avg_sq", vec(agent.actor_optimizer().size()), agent.actor_optimizer().second_moments());
    f("optim.critic.exp_avg", vec(agent.critic_optimizer().size()), agent.critic_optimizer().first_moments());
    f("optim.critic.exp_avg_sq", vec(agent.critic_optimizer().size()), agent.critic_optimizer().second_moments());
    if constexpr (!is_td3_agent<std::remove_const_t<AgentT>>) {
      f("optim.alpha.exp_avg", vec(1), agent.alpha_optimizer().first_moments());
      f("optim.alpha.exp_avg_sq", vec(1), agent.alpha_optimizer().second_moments());
    }
  }
}

// Whether every float in a tensor's bytes is finite (and, with `non_negative`, >= 0); the bytes
// of a file's tensor need not be aligned for float.
inline bool all_finite_floats(std::span<const std::byte> bytes, bool non_negative = false) {
  for (std::size_t i = 0; i + sizeof(float) <= bytes.size(); i += sizeof(float)) {
    float x;
    std::memcpy(&x, bytes.data() + i, sizeof x);
    if (!std::isfinite(x) || (non_negative && x < 0.0f)) return false;
  }
  return true;
}
// Adam's second moments are sums of squares: a negative one would make its step NaN.
inline bool is_second_moment(const std::string& name) { return name.ends_with(".exp_avg_sq"); }
// What a tensor that fails all_finite_floats holds, for the message.
inline const char* holds_what(const std::string& name) {
  return is_second_moment(name) ? " holds NaN, Inf or a negative value" : " holds NaN or Inf";
}

// The agent's one float besides its tensors: SAC's log_alpha, TD3's last actor loss (PPO has none).
template <class AgentT>
float agent_scalar(const AgentT& agent) {
  if constexpr (is_td3_agent<AgentT>) {
    return agent.last_actor_loss();
  } else {
    return agent.log_alpha();
  }
}
template <class AgentT>
constexpr const char* agent_scalar_name() {
  return is_td3_agent<AgentT> ? "td3.last_actor_loss" : "log_alpha";
}

// The first agent tensor that holds NaN or Inf (or a negative second moment), as "the agent's
// <name> ..."; nullopt when the agent can be saved. A trained agent never holds one: one that
// does has diverged, and a file of it could not be loaded.
template <class AgentT>
std::optional<std::string> unsavable_tensor(const AgentT& agent) {
  std::optional<std::string> bad;
  for_each_agent_tensor(agent, [&](const std::string& name, const std::vector<std::int64_t>&, auto span) {
    if (!bad && !all_finite_floats(std::as_bytes(span), is_second_moment(name))) bad = "the agent's " + name + holds_what(name);
  });
  if constexpr (is_ppo_agent<AgentT>) {
    const auto& o = agent.observation_statistics();
    if (!bad && !o.valid_state(o.mean(), o.variance(), o.count())) bad = "the agent's observation statistics are not finite";
  } else {
    if (!bad && !std::isfinite(agent_scalar(agent))) bad = std::string("the agent's ") + agent_scalar_name<AgentT>() + " is not finite";
  }
  return bad;
}

// PPO's state besides its float tensors: the optimiser's step count and (annealed) learning rate,
// the action-noise and shuffle generators, the last epoch's order, the observation statistics.
template <int S, int A, class H>
void write_ppo_state(TensorWriter& w, const PpoAgent<S, A, H>& agent) {
  const std::int64_t steps[1] = {agent.optimizer().steps()};
  w.add("optim.steps", Dtype::i64, {1}, std::span<const std::int64_t>(steps));
  const double lr[1] = {agent.optimizer().options().lr};
  w.add("optim.lr", Dtype::f64, {1}, std::span<const double>(lr));
  w.add("rng.agent", Dtype::u64, {4}, std::span<const std::uint64_t>(agent.rng().state()));
  w.add("rng.shuffle", Dtype::u64, {4}, std::span<const std::uint64_t>(agent.shuffle_rng().state()));
  const std::span<const std::uint32_t> order = agent.epoch_order();
  const std::vector<std::uint64_t> order64(order.begin(), order.end());
  w.add("ppo.epoch_order", Dtype::u64, {std::int64_t(order64.size())}, std::span<const std::uint64_t>(order64));
  const auto& o = agent.observation_statistics();
  w.add("obs_norm.mean", Dtype::f64, {S}, std::span<const double>(o.mean().data(), S));
  w.add("obs_norm.var", Dtype::f64, {S}, std::span<const double>(o.variance().data(), S));
  const double count[1] = {o.count()};
  w.add("obs_norm.count", Dtype::f64, {1}, std::span<const double>(count));
  w.metadata("normalize_observations", agent.options().normalize_observations ? "true" : "false");
}

// Writes the agent's metadata and tensors into `w`, or, for an agent holding NaN or Inf, nothing
// and a non_finite Error.
template <CheckpointAgent AgentT>
Expected<void> write_agent(TensorWriter& w, const AgentT& agent) {
  if (std::optional<std::string> bad = unsavable_tensor(agent)) return fail(ErrorCode::non_finite, *bad + ": nothing written");
  w.metadata("format", "sac.checkpoint");
  w.metadata("format_version", std::to_string(checkpoint_version));
  w.metadata("agent", agent_kind<AgentT>());
  w.metadata("critics", critic_count(agent));
  w.metadata("state_size", std::to_string(AgentT::state_size));
  w.metadata("action_size", std::to_string(AgentT::action_size));
  w.metadata("hidden", HiddenText<typename AgentT::HiddenLayers>::text());
  w.metadata("scalar", "F32");
  w.metadata("options", options_text(agent.options()));
  for_each_agent_tensor(agent, [&](const std::string& name, std::vector<std::int64_t> shape, auto span) {
    w.add(name, dtype_of<typename decltype(span)::element_type>(), std::move(shape),
          std::span<const typename decltype(span)::element_type>(span));
  });
  if constexpr (is_ppo_agent<AgentT>) {
    write_ppo_state(w, agent);
  } else {
    const float scalar[1] = {agent_scalar(agent)};
    w.add(agent_scalar_name<AgentT>(), Dtype::f32, {1}, std::span<const float>(scalar));
    // The third count: SAC's alpha optimiser's steps, TD3's updates (policy_delay's count).
    const std::int64_t third = [&]() -> std::int64_t {
      if constexpr (is_td3_agent<AgentT>) {
        return agent.updates();
      } else {
        return agent.alpha_optimizer().steps();
      }
    }();
    const std::int64_t steps[3] = {agent.actor_optimizer().steps(), agent.critic_optimizer().steps(), third};
    w.add("optim.steps", Dtype::i64, {3}, std::span<const std::int64_t>(steps));
    w.add("rng.agent", Dtype::u64, {4}, std::span<const std::uint64_t>(agent.rng().state()));
  }
  return ok();
}

// The kind of agent a file holds ("sac", "td3" or "ppo"), once its format and version are checked.
inline Expected<std::string> held_kind(const TensorFile& f) {
  const std::string* format = f.metadata("format");
  if (format == nullptr || *format != "sac.checkpoint") return fail(ErrorCode::mismatch, "not a sac checkpoint");
  const std::string* version = f.metadata("format_version");
  if (version == nullptr || (*version != std::to_string(checkpoint_version) && *version != "1")) {
    return fail(ErrorCode::unsupported, "checkpoint format version " + (version ? printable(*version) : std::string("?")) +
                                            " is not supported (this build reads versions 1 and " + std::to_string(checkpoint_version) + ")");
  }
  // Version 1 held SAC agents and said nothing of the kind or the critics; version 2 names both.
  const std::string* kind = f.metadata("agent");
  const std::string* critics = f.metadata("critics");
  if (*version != "1" && (kind == nullptr || critics == nullptr)) {
    return fail(ErrorCode::corrupt_data, "checkpoint metadata lacks the agent or critics entry");
  }
  return kind != nullptr ? *kind : std::string("sac");
}

// Checks the format, version, kind of agent, critic count and sizes of a file against an agent's.
template <CheckpointAgent AgentT>
Expected<void> check_header(const TensorFile& f, const AgentT& agent) {
  const int s = AgentT::state_size, a = AgentT::action_size;
  const std::string hidden = HiddenText<typename AgentT::HiddenLayers>::text();
  const Expected<std::string> held = held_kind(f);
  if (!held) return Unexpected<Error>(held.error());
  if (*held != agent_kind<AgentT>()) {
    return fail(ErrorCode::mismatch, "checkpoint holds a " + printable(*held) + " agent, this agent is " + agent_kind<AgentT>());
  }
  const std::string* critics = f.metadata("critics");
  const std::string wanted = critic_count(agent);
  if (critics != nullptr && *critics != wanted) {
    return fail(ErrorCode::mismatch,
                "checkpoint's agent has " + printable(*critics) + " critic(s), this agent " + wanted + " (twin_critics differs)");
  }
  if constexpr (is_ppo_agent<AgentT>) {
    // Statistics loaded into an agent that does not normalise (or none into one that does) would
    // change every action unsaid.
    const std::string* normalizes = f.metadata("normalize_observations");
    const std::string mine = agent.options().normalize_observations ? "true" : "false";
    if (normalizes == nullptr) return fail(ErrorCode::corrupt_data, "checkpoint metadata lacks the normalize_observations entry");
    if (*normalizes != mine) {
      return fail(ErrorCode::mismatch, "checkpoint's agent has normalize_observations " + printable(*normalizes) + ", this agent " + mine);
    }
  }
  const std::string *fs = f.metadata("state_size"), *fa = f.metadata("action_size"), *fh = f.metadata("hidden");
  const std::string* scalar = f.metadata("scalar");
  if (!fs || !fa || !fh || !scalar) return fail(ErrorCode::corrupt_data, "checkpoint metadata lacks sizes");
  if (*scalar != "F32") return fail(ErrorCode::mismatch, "checkpoint holds " + printable(*scalar) + " parameters, this agent F32");
  if (*fs != std::to_string(s) || *fa != std::to_string(a) || *fh != hidden) {
    return fail(ErrorCode::mismatch, "checkpoint is for state size " + printable(*fs) + ", action size " + printable(*fa) + ", hidden (" +
                                         printable(*fh) + "); this agent has " + std::to_string(s) + ", " + std::to_string(a) + ", (" +
                                         hidden + ")");
  }
  return ok();
}

// A pending copy from the file into the agent; made only once every tensor has been checked.
struct Copy {
  std::span<const std::byte> from;
  std::span<std::byte> to;
};

template <class AgentT>
Expected<void> stage_agent(const TensorFile& f, AgentT& agent, std::vector<Copy>& copies) {
  if (Expected<void> h = check_header(f, agent); !h) return h;
  Expected<void> result = ok();
  for_each_agent_tensor(agent, [&](const std::string& name, const std::vector<std::int64_t>& shape, auto span) {
    if (!result) return;
    Expected<std::span<const std::byte>> t = f.tensor(name, dtype_of<typename decltype(span)::element_type>(), shape);
    if (!t) {
      result = Unexpected<Error>(t.error());
      return;
    }
    if (!all_finite_floats(*t, is_second_moment(name))) {
      result = fail(ErrorCode::corrupt_data, "checkpoint's " + name + holds_what(name));
      return;
    }
    copies.push_back({*t, std::as_writable_bytes(span)});
  });
  return result;
}

inline void apply(const std::vector<Copy>& copies) {
  for (const Copy& c : copies) std::memcpy(c.to.data(), c.from.data(), c.to.size());
}

template <class T, std::size_t N>
Expected<std::array<T, N>> read_array(const TensorFile& f, const std::string& name) {
  Expected<std::span<const std::byte>> t = f.tensor(name, dtype_of<T>(), {std::int64_t(N)});
  if (!t) return Unexpected<Error>(t.error());
  std::array<T, N> out{};
  std::memcpy(out.data(), t->data(), sizeof(T) * N);
  return out;
}

// Whether a saved xoshiro256++ state is all zeros: the generator never reaches it, and would
// draw nothing but zeros from it.
inline bool all_zero(const std::array<std::uint64_t, 4>& state) { return (state[0] | state[1] | state[2] | state[3]) == 0; }
}  // namespace detail

/// Saves the agent: parameters, target critics, Adam moments and step counts, log_alpha and its
/// random-number state. The write is atomic. An agent holding NaN or Inf (it diverged) is a
/// non_finite Error and the file is left as it was.
template <int S, int A, class H>
Expected<void> save_agent(const std::filesystem::path& path, const Agent<S, A, H>& agent) {
  TensorWriter w;
  if (Expected<void> written = detail::write_agent(w, agent); !written) return written;
  return w.write_atomic(path);
}

/// Saves a TD3 (or DDPG) agent: actor, target actor, critics and their targets, Adam moments and
/// step counts, the update count (policy_delay's phase), the last actor loss and the noise
/// generator's state. As the SAC overload: atomic, and nothing written for an agent holding NaN or Inf.
template <int S, int A, class H>
Expected<void> save_agent(const std::filesystem::path& path, const Td3Agent<S, A, H>& agent) {
  TensorWriter w;
  if (Expected<void> written = detail::write_agent(w, agent); !written) return written;
  return w.write_atomic(path);
}

namespace detail {
// Checks the state a SAC or TD3 agent holds besides its float tensors; returns what sets it.
template <class AgentT>
Expected<std::function<void()>> stage_state(const TensorFile& f, AgentT& agent) {
  Expected<std::array<float, 1>> scalar = read_array<float, 1>(f, agent_scalar_name<AgentT>());
  Expected<std::array<std::int64_t, 3>> steps = read_array<std::int64_t, 3>(f, "optim.steps");
  Expected<std::array<std::uint64_t, 4>> rng = read_array<std::uint64_t, 4>(f, "rng.agent");
  if (!scalar) return Unexpected<Error>(scalar.error());
  if (!steps) return Unexpected<Error>(steps.error());
  if (!rng) return Unexpected<Error>(rng.error());
  if ((*steps)[0] < 0 || (*steps)[1] < 0 || (*steps)[2] < 0) return fail(ErrorCode::corrupt_data, "negative optimiser step count");
  if (all_zero(*rng)) return fail(ErrorCode::corrupt_data, "all-zero random state");
  if (!std::isfinite((*scalar)[0])) return fail(ErrorCode::corrupt_data, std::string(agent_scalar_name<AgentT>()) + " is not finite");
  return std::function<void()>([&agent, scalar = (*scalar)[0], steps = *steps, rng = *rng] {
    agent.actor_optimizer().set_steps(steps[0]);
    agent.critic_optimizer().set_steps(steps[1]);
    if constexpr (is_td3_agent<AgentT>) {
      agent.set_update_state(steps[2], scalar);
    } else {
      agent.set_log_alpha(scalar);
      agent.alpha_optimizer().set_steps(steps[2]);
    }
    agent.rng().set_state(rng);
  });
}

// Checks what write_ppo_state wrote; returns what sets it.
template <int S, int A, class H>
Expected<std::function<void()>> stage_state(const TensorFile& f, PpoAgent<S, A, H>& agent) {
  Expected<std::array<std::int64_t, 1>> steps = read_array<std::int64_t, 1>(f, "optim.steps");
  Expected<std::array<double, 1>> lr = read_array<double, 1>(f, "optim.lr");
  Expected<std::array<std::uint64_t, 4>> rng = read_array<std::uint64_t, 4>(f, "rng.agent");
  Expected<std::array<std::uint64_t, 4>> shuffle = read_array<std::uint64_t, 4>(f, "rng.shuffle");
  Expected<std::array<double, std::size_t(S)>> mean = read_array<double, std::size_t(S)>(f, "obs_norm.mean");
  Expected<std::array<double, std::size_t(S)>> var = read_array<double, std::size_t(S)>(f, "obs_norm.var");
  Expected<std::array<double, 1>> count = read_array<double, 1>(f, "obs_norm.count");
  for (const Error* e : {steps ? nullptr : &steps.error(), lr ? nullptr : &lr.error(), rng ? nullptr : &rng.error(),
                         shuffle ? nullptr : &shuffle.error(), mean ? nullptr : &mean.error(), var ? nullptr : &var.error(),
                         count ? nullptr : &count.error()}) {
    if (e != nullptr) return Unexpected<Error>(*e);
  }
  const std::size_t rollout_steps = agent.epoch_order().size();
  const std::optional<std::vector<std::int64_t>> order_shape = f.shape("ppo.epoch_order");
  if (order_shape && order_shape->size() == 1 && (*order_shape)[0] != std::int64_t(rollout_steps)) {
    return fail(ErrorCode::mismatch, "checkpoint's agent has rollout_steps " + std::to_string((*order_shape)[0]) + ", this agent " +
                                         std::to_string(rollout_steps));
  }
  Expected<std::span<const std::byte>> order_bytes = f.tensor("ppo.epoch_order", Dtype::u64, {std::int64_t(rollout_steps)});
  if (!order_bytes) return Unexpected<Error>(order_bytes.error());
  std::vector<std::uint32_t> order(rollout_steps);
  for (std::size_t i = 0; i < rollout_steps; ++i) {
    std::uint64_t v;
    std::memcpy(&v, order_bytes->data() + i * sizeof v, sizeof v);
    order[i] = v <= 0xFFFFFFFFu ? std::uint32_t(v) : 0xFFFFFFFFu;  // out of range either way: refused below
  }
  if (!agent.is_permutation_of_steps(order)) return fail(ErrorCode::corrupt_data, "checkpoint's ppo.epoch_order is not a permutation of the rollout's steps");
  if ((*steps)[0] < 0) return fail(ErrorCode::corrupt_data, "negative optimiser step count");
  if (!((*lr)[0] > 0.0 && std::isfinite((*lr)[0]))) return fail(ErrorCode::corrupt_data, "checkpoint's optim.lr is not a positive finite rate");
  if (all_zero(*rng) || all_zero(*shuffle)) return fail(ErrorCode::corrupt_data, "all-zero random state");
  using Stats = RunningMeanStd<S>;
  typename Stats::Vector m, v;
  for (int j = 0; j < S; ++j) {
    m[j] = (*mean)[std::size_t(j)];
    v[j] = (*var)[std::size_t(j)];
  }
  if (!Stats::valid_state(m, v, (*count)[0])) {
    return fail(ErrorCode::corrupt_data, "checkpoint's observation statistics are not finite, or a variance is negative, or the count not positive");
  }
  return std::function<void()>([&agent, steps = (*steps)[0], lr = (*lr)[0], rng = *rng, shuffle = *shuffle, order = std::move(order), m, v,
                                count = (*count)[0]] {
    agent.optimizer().set_steps(steps);
    agent.optimizer().set_learning_rate(lr);
    agent.rng().set_state(rng);
    agent.shuffle_rng().set_state(shuffle);
    agent.set_epoch_order(order);
    agent.observation_statistics().set_state(m, v, count);
  });
}

// Checks every agent tensor and the rest of an agent's state in an already-read file; returns what
// applies them all (while `f` lives: it copies from its bytes), having changed nothing.
template <class AgentT>
Expected<std::function<void()>> stage_whole_agent(const TensorFile& f, AgentT& agent) {
  std::vector<Copy> copies;
  if (Expected<void> s = stage_agent(f, agent, copies); !s) return Unexpected<Error>(s.error());
  Expected<std::function<void()>> rest = stage_state(f, agent);
  if (!rest) return Unexpected<Error>(rest.error());
  return std::function<void()>([copies = std::move(copies), rest = std::move(*rest)] {
    apply(copies);
    rest();
  });
}

// stage_whole_agent, then its changes (or, on an Error, none).
template <class AgentT>
Expected<void> load_agent_from(const TensorFile& f, AgentT& agent) {
  Expected<std::function<void()>> staged = stage_whole_agent(f, agent);
  if (!staged) return Unexpected<Error>(staged.error());
  (*staged)();
  return ok();
}
}  // namespace detail

/// Saves a PPO agent: mu, log sigma, V, the optimiser's moments, step count and (annealed)
/// learning rate, both generators, the last epoch's order and the observation statistics, so that
/// a loaded agent acts, evaluates and updates in the same bits. train_ppo's loop itself (the
/// rollout in progress, the reward scaler) is not saved: a new train_ppo call starts a new one.
/// Atomic, and nothing written for an agent holding NaN or Inf.
template <int S, int A, class H>
Expected<void> save_agent(const std::filesystem::path& path, const PpoAgent<S, A, H>& agent) {
  TensorWriter w;
  if (Expected<void> written = detail::write_agent(w, agent); !written) return written;
  return w.write_atomic(path);
}

/// Loads what save_agent (or save_checkpoint) wrote, read into `f`, into `agent`; on any error
/// (another kind of agent, wrong sizes, dtype, unknown version) the agent is left unchanged. The
/// agent keeps its own options (learning rates, alpha mode, products, ...): to act and learn as the
/// saved agent did, make it from saved_options<SacOptions>(f) first.
template <int S, int A, class H>
Expected<void> load_agent(const TensorFile& f, Agent<S, A, H>& agent) {
  return detail::load_agent_from(f, agent);
}

/// Loads what save_agent (or save_checkpoint) wrote for a TD3 or DDPG agent, read into `f`, into
/// `agent`; on any error (a SAC file, another critic count, wrong sizes, ...) the agent is left unchanged.
/// The agent keeps its own options, as above (saved_options<Td3Options>(f) gives the saved ones).
template <int S, int A, class H>
Expected<void> load_agent(const TensorFile& f, Td3Agent<S, A, H>& agent) {
  return detail::load_agent_from(f, agent);
}

/// Loads what save_agent wrote for a PPO agent, read into `f`, into `agent`; on any error (another
/// kind of agent, rollout_steps or normalize_observations, wrong sizes, ...) the agent is left unchanged.
template <int S, int A, class H>
Expected<void> load_agent(const TensorFile& f, PpoAgent<S, A, H>& agent) {
  return detail::load_agent_from(f, agent);
}

/// Loads what save_agent (or save_checkpoint) wrote into `agent`; on any error (another kind of
/// agent, wrong sizes, dtype, truncated file, bad checksum, unknown version) the agent is left unchanged.
template <int S, int A, class H>
Expected<void> load_agent(const std::filesystem::path& path, Agent<S, A, H>& agent) {
  Expected<TensorFile> f = TensorFile::read(path);
  if (!f) return Unexpected<Error>(f.error());
  return load_agent(*f, agent);
}

/// Loads what save_agent (or save_checkpoint) wrote for a TD3 or DDPG agent into `agent`; on any
/// error the agent is left unchanged.
template <int S, int A, class H>
Expected<void> load_agent(const std::filesystem::path& path, Td3Agent<S, A, H>& agent) {
  Expected<TensorFile> f = TensorFile::read(path);
  if (!f) return Unexpected<Error>(f.error());
  return load_agent(*f, agent);
}

/// Loads what save_agent wrote for a PPO agent into `agent`; on any error the agent is left unchanged.
template <int S, int A, class H>
Expected<void> load_agent(const std::filesystem::path& path, PpoAgent<S, A, H>& agent) {
  Expected<TensorFile> f = TensorFile::read(path);
  if (!f) return Unexpected<Error>(f.error());
  return load_agent(*f, agent);
}

/// The options a checkpoint's agent was saved with (its "options" entry), to make an agent that
/// acts and learns as the saved one: `saved_options<SacOptions>(file)`, then `Agent<S, A, H>::create`
/// with them, then load_agent. Fields that an older file does not name keep their defaults; `threads`
/// is 1 (it is not saved). A file of another kind of agent is a mismatch Error; a missing or
/// malformed entry (see parse_options_text) is corrupt_data.
template <detail::SavedOptions O>
Expected<O> saved_options(const TensorFile& f) {
  const Expected<std::string> held = detail::held_kind(f);
  if (!held) return Unexpected<Error>(held.error());
  const std::string wanted = detail::options_kind<O>();
  if (*held != wanted) return fail(ErrorCode::mismatch, "checkpoint holds a " + printable(*held) + " agent, not a " + wanted + " one");
  const std::string* text = f.metadata("options");
  if (text == nullptr) return fail(ErrorCode::corrupt_data, "checkpoint metadata lacks the options entry");
  Expected<O> o = parse_options_text<O>(*text);
  if (!o) return fail(o.error().code, "checkpoint's " + o.error().detail);
  return o;
}

/// Reads `path` and returns saved_options(const TensorFile&) of it.
template <detail::SavedOptions O>
Expected<O> saved_options(const std::filesystem::path& path) {
  Expected<TensorFile> f = TensorFile::read(path);
  if (!f) return Unexpected<Error>(f.error());
  return saved_options<O>(*f);
}

/// Saves the agent and the training loop: counters, the four seed streams, the episode in
/// progress, the task's state (when it is a StatefulEnvironment) and, if `with_buffer`, the
/// replay buffer. Resuming from it continues bit for bit (with the buffer and a stateful task).
/// `extra` adds metadata entries (the command line records the task's name); a key that the
/// checkpoint writes itself ("format", "options", ...) is an invalid_options Error. An agent
/// holding NaN or Inf (it diverged) is a non_finite Error, and a trainer whose step an exception
/// left half done (Trainer::torn_step) an invalid_state one. After an Error the file is as it was.
template <Environment E, int S, int A, class H, class AgentT>
Expected<void> save_checkpoint(const std::filesystem::path& path, Trainer<E, S, A, H, AgentT>& trainer, bool with_buffer = true,
                               const std::map<std::string, std::string>& extra = {}) {
  if (Expected<void> whole = trainer.not_torn("save_checkpoint"); !whole) {
    return fail(ErrorCode::invalid_state, whole.error().detail + ": nothing written");
  }
  TensorWriter w;
  if (Expected<void> written = detail::write_agent(w, std::as_const(trainer.agent())); !written) return written;
  using Loop = typename Trainer<E, S, A, H, AgentT>::LoopState;
  const Loop loop = trainer.loop_state();
  const std::int64_t counters[4] = {loop.step, loop.updates, loop.episodes, loop.started ? 1 : 0};
  w.add("loop.counters", Dtype::i64, {4}, std::span<const std::int64_t>(counters));
  w.add("rng.resets", Dtype::u64, {4}, std::span<const std::uint64_t>(loop.reset_seeds));
  w.add("rng.random_actions", Dtype::u64, {4}, std::span<const std::uint64_t>(loop.random_actions));
  w.add("rng.sampling", Dtype::u64, {4}, std::span<const std::uint64_t>(loop.sampling));
  w.add("rng.evaluation", Dtype::u64, {4}, std::span<const std::uint64_t>(loop.eval_seeds));
  w.add("loop.observation", Dtype::f32, {S}, std::span<const float>(loop.observation.data(), S));
  const double episode[2] = {loop.episode_return, double(loop.episode_length)};
  w.add("loop.episode", Dtype::f64, {2}, std::span<const double>(episode));
  if constexpr (StatefulEnvironment<E>) {
    const std::vector<double> env_state = trainer.env().save_state();
    w.add("env.state", Dtype::f64, {std::int64_t(env_state.size())}, std::span<const double>(env_state));
    w.metadata("resume", "exact");
  } else {
    w.metadata("resume", "episode-restart");  // the task's state cannot be saved: a new episode starts
  }
  const auto& b = trainer.buffer();
  if (with_buffer) {
    const std::uint64_t info[3] = {b.capacity(), b.size(), b.next_index()};
    const auto n = std::int64_t(b.size());
    w.add("replay.info", Dtype::u64, {3}, std::span<const std::uint64_t>(info));
    w.add("replay.states", Dtype::f32, {n, S}, b.raw_states());
    w.add("replay.actions", Dtype::f32, {n, A}, b.raw_actions());
    w.add("replay.rewards", Dtype::f32, {n}, b.raw_rewards());
    w.add("replay.next_states", Dtype::f32, {n, S}, b.raw_next_states());
    w.add("replay.terminated", Dtype::u8, {n}, b.raw_terminated());
  }
  // The caller's entries last: one of the checkpoint's own keys replaced the caller's value
  // without a word before (or, taken after them, would make the file unreadable).
  for (const auto& [k, v] : extra) {
    if (k == TensorWriter::checksum_key || w.has_metadata(k)) {
      return fail(ErrorCode::invalid_options, "save_checkpoint: the extra metadata key \"" + k +
                                                  "\" is one of the checkpoint's own: nothing written");
    }
    w.metadata(k, v);
  }
  return w.write_atomic(path);
}

/// Loads a save_checkpoint file, read into `f`, into `trainer` (and its agent and task). Checks
/// everything first; on error nothing changes. A file without the replay buffer empties the
/// trainer's buffer.
template <Environment E, int S, int A, class H, class AgentT>
Expected<void> load_checkpoint(const TensorFile& f, Trainer<E, S, A, H, AgentT>& trainer) {
  if (Expected<void> h = detail::check_header(f, trainer.agent()); !h) return h;
  auto counters = detail::read_array<std::int64_t, 4>(f, "loop.counters");
  auto resets = detail::read_array<std::uint64_t, 4>(f, "rng.resets");
  auto actions = detail::read_array<std::uint64_t, 4>(f, "rng.random_actions");
  auto sampling = detail::read_array<std::uint64_t, 4>(f, "rng.sampling");
  auto evaluation = detail::read_array<std::uint64_t, 4>(f, "rng.evaluation");
  auto observation = detail::read_array<float, std::size_t(S)>(f, "loop.observation");
  auto episode = detail::read_array<double, 2>(f, "loop.episode");
  for (const Error* e : {counters ? nullptr : &counters.error(), resets ? nullptr : &resets.error(),
                         actions ? nullptr : &actions.error(), sampling ? nullptr : &sampling.error(),
                         evaluation ? nullptr : &evaluation.error(), observation ? nullptr : &observation.error(),
                         episode ? nullptr : &episode.error()}) {
    if (e != nullptr) return Unexpected<Error>(*e);
  }
  if ((*counters)[0] < 0 || (*counters)[1] < 0 || (*counters)[2] < 0) return fail(ErrorCode::corrupt_data, "negative loop counters");
  // The episode in progress: a finite return and a whole length of at most 2^53 steps, where
  // doubles still count every step (converting a larger double, or NaN, to an integer could be
  // undefined behaviour).
  const double length = (*episode)[1];
  if (!std::isfinite((*episode)[0]) || !(length >= 0 && length <= 0x1p53) || length != std::floor(length)) {
    return fail(ErrorCode::corrupt_data, "checkpoint's episode in progress (return, length) is not a finite return and a whole length");
  }
  if (detail::all_zero(*resets) || detail::all_zero(*actions) || detail::all_zero(*sampling) || detail::all_zero(*evaluation)) {
    return fail(ErrorCode::corrupt_data, "checkpoint holds an all-zero generator state");
  }
  if (!detail::all_finite_floats(std::as_bytes(std::span<const float>(*observation)))) {
    return fail(ErrorCode::corrupt_data, "checkpoint's loop.observation holds NaN or Inf");
  }
  std::vector<double> env_state;
  if constexpr (StatefulEnvironment<E>) {
    const auto shape = f.shape("env.state");
    if (!shape || shape->size() != 1) return fail(ErrorCode::mismatch, "checkpoint has no task state (saved from another task?)");
    Expected<std::span<const std::byte>> t = f.tensor("env.state", Dtype::f64, *shape);
    if (!t) return Unexpected<Error>(t.error());
    env_state.resize(std::size_t((*shape)[0]));
    std::memcpy(env_state.data(), t->data(), t->size());
    // Validate on a copy of the task so that a bad state changes nothing.
    E probe = trainer.env();
    if (Expected<void> ok_state = probe.load_state(env_state); !ok_state) return ok_state;
  }
  // The replay buffer, if saved: check it before touching anything.
  const bool has_buffer = f.contains("replay.info");
  if (!has_buffer) {
    // A file saved without the buffer has none of its tensors: one without replay.info that holds
    // the others is corrupt, and resuming from it with an empty buffer would lose them unsaid.
    for (const char* name : {"replay.states", "replay.actions", "replay.rewards", "replay.next_states", "replay.terminated"}) {
      if (f.contains(name)) return fail(ErrorCode::corrupt_data, std::string("checkpoint holds ") + name + " but no replay.info");
    }
  }
  std::array<std::uint64_t, 3> info{};
  std::span<const std::byte> rs, ra, rr, rn, rt;
  if (has_buffer) {
    auto i = detail::read_array<std::uint64_t, 3>(f, "replay.info");
    if (!i) return Unexpected<Error>(i.error());
    info = *i;
    if (info[0] != trainer.buffer().capacity()) {
      return fail(ErrorCode::mismatch, "checkpoint's replay capacity " + std::to_string(info[0]) + " differs from " +
                                           std::to_string(trainer.buffer().capacity()));
    }
    if (info[1] > info[0] || info[2] >= info[0] || (info[1] < info[0] && info[2] != info[1])) {
      return fail(ErrorCode::corrupt_data, "checkpoint's replay size and next index are inconsistent");
    }
    const auto n = std::int64_t(info[1]);
    auto get = [&](const char* name, Dtype d, std::vector<std::int64_t> shape, std::span<const std::byte>& out) -> Expected<void> {
      Expected<std::span<const std::byte>> t = f.tensor(name, d, shape);
      if (!t) return Unexpected<Error>(t.error());
      out = *t;
      return ok();
    };
    for (Expected<void> r : {get("replay.states", Dtype::f32, {n, S}, rs), get("replay.actions", Dtype::f32, {n, A}, ra),
                             get("replay.rewards", Dtype::f32, {n}, rr), get("replay.next_states", Dtype::f32, {n, S}, rn),
                             get("replay.terminated", Dtype::u8, {n}, rt)}) {
      if (!r) return r;
    }
    // The training loop stores only finite transitions, done flags 0 or 1.
    for (const auto& [name, bytes] : {std::pair<const char*, std::span<const std::byte>>{"replay.states", rs}, {"replay.actions", ra},
                                      {"replay.rewards", rr}, {"replay.next_states", rn}}) {
      if (!detail::all_finite_floats(bytes)) return fail(ErrorCode::corrupt_data, std::string("checkpoint's ") + name + " holds NaN or Inf");
    }
    for (const std::byte d : rt) {
      if (d != std::byte{0} && d != std::byte{1}) return fail(ErrorCode::corrupt_data, "checkpoint's replay.terminated holds a flag other than 0 or 1");
    }
  }
  // The agent's tensors and state, checked; applied below with everything else.
  Expected<std::function<void()>> agent_load = detail::stage_whole_agent(f, trainer.agent());
  if (!agent_load) return Unexpected<Error>(agent_load.error());
  // A task whose state is not in the file starts a new episode from the next seed. Its first
  // observation is checked as the loop checks every reset's: a NaN one would reach the policy.
  Observation<S> first = Observation<S>::Zero();
  RngState resets_after = *resets;
  if constexpr (!StatefulEnvironment<E>) {
    Rng resets_rng;
    resets_rng.set_state(*resets);
    first = trainer.env().reset(resets_rng.next_u64());
    resets_after = resets_rng.state();
    if (std::optional<std::string> bad = non_finite_entry<S>(first, "observation")) {
      return fail(ErrorCode::non_finite, "the task's reset " + *bad + " (the trainer is unchanged; the task was reset)");
    }
  }
  // Everything is checked: now it changes.
  (*agent_load)();
  if (has_buffer) {
    auto floats = [](std::span<const std::byte> b) {
      return std::span<const float>(reinterpret_cast<const float*>(b.data()), b.size() / sizeof(float));
    };
    Expected<void> r = trainer.buffer().restore(floats(rs), floats(ra), floats(rr), floats(rn),
                                                std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(rt.data()), rt.size()),
                                                std::size_t(info[1]), std::size_t(info[2]));
    if (!r) return r;
  } else {
    trainer.buffer().clear();  // what the trainer held belongs to another run
  }
  typename Trainer<E, S, A, H, AgentT>::LoopState loop;
  loop.step = (*counters)[0];
  loop.updates = (*counters)[1];
  loop.episodes = (*counters)[2];
  loop.started = (*counters)[3] != 0;
  loop.reset_seeds = *resets;
  loop.random_actions = *actions;
  loop.sampling = *sampling;
  loop.eval_seeds = *evaluation;
  for (int j = 0; j < S; ++j) loop.observation[j] = (*observation)[std::size_t(j)];
  loop.episode_return = (*episode)[0];
  loop.episode_length = static_cast<long long>((*episode)[1]);
  if constexpr (StatefulEnvironment<E>) {
    (void)trainer.env().load_state(env_state);  // checked above
  } else {
    loop.observation = first;  // the new episode's, reset above
    loop.reset_seeds = resets_after;
    loop.episode_return = 0;
    loop.episode_length = 0;
    loop.started = true;
  }
  trainer.set_loop_state(loop);
  return ok();
}

/// Reads `path` and loads it with load_checkpoint(const TensorFile&, ...) above; a file that cannot
/// be read or fails its checks changes nothing.
template <Environment E, int S, int A, class H, class AgentT>
Expected<void> load_checkpoint(const std::filesystem::path& path, Trainer<E, S, A, H, AgentT>& trainer) {
  Expected<TensorFile> f = TensorFile::read(path);
  if (!f) return Unexpected<Error>(f.error());
  return load_checkpoint(*f, trainer);
}

}  // namespace sac::rl
