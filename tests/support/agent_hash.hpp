// Test support: a fingerprint of everything a SAC or TD3 agent holds (parameters, targets, Adam
// moments and step counts, the temperature or the last actor loss, the generator's state), so that
// a test asserts two agents hold the same bits in one comparison.
#pragma once
#include <cstdint>
#include <vector>

import sac.rl;

namespace sac::test {

/// A fingerprint of everything a SAC agent holds.
template <int S, int A, class H>
std::uint64_t agent_hash(const sac::rl::Agent<S, A, H>& a) {
  std::uint64_t h = sac::nn::hash_bits(a.policy().network().parameters());
  h = sac::nn::hash_bits(a.critic().q1_network().parameters(), h);
  h = sac::nn::hash_bits(a.critic().q2_network().parameters(), h);
  h = sac::nn::hash_bits(a.target_critic().q1_network().parameters(), h);
  h = sac::nn::hash_bits(a.target_critic().q2_network().parameters(), h);
  h = sac::nn::hash_bits(a.actor_optimizer().second_moments(), h);
  h = sac::nn::hash_bits(a.critic_optimizer().first_moments(), h);
  h = sac::nn::hash_bits(std::vector<float>{a.log_alpha()}, h);
  for (std::uint64_t w : a.rng().state()) h = h * 31 + w;
  return h + std::uint64_t(a.actor_optimizer().steps());
}

/// A fingerprint of everything a TD3 (or DDPG) agent holds.
template <int S, int A, class H>
std::uint64_t agent_hash(const sac::rl::Td3Agent<S, A, H>& a) {
  std::uint64_t h = sac::nn::hash_bits(a.actor().parameters());
  h = sac::nn::hash_bits(a.target_actor().parameters(), h);
  h = sac::nn::hash_bits(a.critic().q1_network().parameters(), h);
  h = sac::nn::hash_bits(a.critic().q2_network().parameters(), h);
  h = sac::nn::hash_bits(a.target_critic().q1_network().parameters(), h);
  h = sac::nn::hash_bits(a.target_critic().q2_network().parameters(), h);
  h = sac::nn::hash_bits(a.actor_optimizer().first_moments(), h);
  h = sac::nn::hash_bits(a.actor_optimizer().second_moments(), h);
  h = sac::nn::hash_bits(a.critic_optimizer().first_moments(), h);
  h = sac::nn::hash_bits(a.critic_optimizer().second_moments(), h);
  h = sac::nn::hash_bits(std::vector<float>{a.last_actor_loss()}, h);
  for (std::uint64_t w : a.rng().state()) h = h * 31 + w;
  return h + std::uint64_t(a.actor_optimizer().steps()) * 7 + std::uint64_t(a.critic_optimizer().steps()) * 3 + std::uint64_t(a.updates());
}

}  // namespace sac::test
