// Test support: a fingerprint of everything a SAC or TD3 agent holds (parameters, targets, Adam
// moments and step counts, the temperature or the last actor loss, the generator's state), so that
// a test asserts two agents hold the same bits in one comparison.
#pragma once
#include <cstdint>
#include <vector>

import sac.rl;

namespace sac::test {

// The parts both kinds of agent hold, each folded into h.
template <class Critic>
std::uint64_t hash_critics(const Critic& online, const Critic& target, std::uint64_t h) {
  h = sac::nn::hash_bits(online.q1_network().parameters(), h);
  h = sac::nn::hash_bits(online.q2_network().parameters(), h);
  h = sac::nn::hash_bits(target.q1_network().parameters(), h);
  return sac::nn::hash_bits(target.q2_network().parameters(), h);
}
template <class Adam>
std::uint64_t hash_adam(const Adam& adam, std::uint64_t h) {
  h = sac::nn::hash_bits(adam.first_moments(), h);
  h = sac::nn::hash_bits(adam.second_moments(), h);
  return h * 31 + std::uint64_t(adam.steps());
}
inline std::uint64_t hash_rng(const sac::Rng& rng, std::uint64_t h) {
  for (std::uint64_t w : rng.state()) h = h * 31 + w;
  return h;
}

/// A fingerprint of everything a SAC agent holds.
template <int S, int A, class H>
std::uint64_t agent_hash(const sac::rl::Agent<S, A, H>& a) {
  std::uint64_t h = sac::nn::hash_bits(a.policy().network().parameters());
  h = hash_critics(a.critic(), a.target_critic(), h);
  h = hash_adam(a.actor_optimizer(), h);
  h = hash_adam(a.critic_optimizer(), h);
  h = hash_adam(a.alpha_optimizer(), h);
  h = sac::nn::hash_bits(std::vector<float>{a.log_alpha()}, h);
  return hash_rng(a.rng(), h);
}

/// A fingerprint of everything a TD3 (or DDPG) agent holds.
template <int S, int A, class H>
std::uint64_t agent_hash(const sac::rl::Td3Agent<S, A, H>& a) {
  std::uint64_t h = sac::nn::hash_bits(a.actor().parameters());
  h = sac::nn::hash_bits(a.target_actor().parameters(), h);
  h = hash_critics(a.critic(), a.target_critic(), h);
  h = hash_adam(a.actor_optimizer(), h);
  h = hash_adam(a.critic_optimizer(), h);
  h = sac::nn::hash_bits(std::vector<float>{a.last_actor_loss()}, h);
  return hash_rng(a.rng(), h) * 31 + std::uint64_t(a.updates());
}

}  // namespace sac::test
