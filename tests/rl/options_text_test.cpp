// The options as a checkpoint's text (options_text) and read back (parse_options_text): every saved
// field comes back in the same bits, fields a text does not name keep their defaults, and a text
// that is not what options_text writes is refused with the word or field named.
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <string>
#include <vector>

import sac.rl;

namespace options_text_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
// SAC's options with every saved field away from its default.
sac::rl::SacOptions unusual_sac() {
  sac::rl::SacOptions o;
  o.actor_lr = 0.1 + 0.2;  // 0.30000000000000004: 17 digits read back to these bits
  o.critic_lr = 1e-3;
  o.alpha_lr = 7e-4;
  o.gamma = 0.97;
  o.tau = 0.01;
  o.batch_size = 100;
  o.alpha_mode = sac::rl::AlphaMode::fixed;
  o.alpha = 0.05;
  o.initial_log_alpha = -1.5;
  o.target_entropy = -0.75;
  o.twin_critics = false;
  o.policy.log_std_min = -5;
  o.policy.log_std_max = 1;
  o.policy.log_prob = sac::rl::LogProbForm::exact;
  o.products = sac::nn::Products::bfloat16;
  o.adam_beta1 = 0.8;
  o.adam_beta2 = 0.99;
  o.adam_eps = 1e-6;
  o.threads = 2;  // not saved
  return o;
}

std::string refusal(const std::string& text) {
  const sac::Expected<sac::rl::SacOptions> o = sac::rl::parse_options_text<sac::rl::SacOptions>(text);
  return o ? std::string("(read)") : o.error().message();
}
}  // namespace

TEST_CASE("SAC's options read back field for field, in the same bits; threads is not saved") {
  const sac::rl::SacOptions o = unusual_sac();
  const std::string text = sac::rl::options_text(o);
  CHECK(text.find("actor_lr=0.30000000000000004 ") == 0);
  CHECK(text.find(" threads=") == std::string::npos);
  const sac::Expected<sac::rl::SacOptions> back = sac::rl::parse_options_text<sac::rl::SacOptions>(text);
  REQUIRE(back.has_value());
  CHECK(back->actor_lr == o.actor_lr);
  CHECK(back->critic_lr == o.critic_lr);
  CHECK(back->alpha_lr == o.alpha_lr);
  CHECK(back->gamma == o.gamma);
  CHECK(back->tau == o.tau);
  CHECK(back->batch_size == 100);
  CHECK(back->alpha_mode == sac::rl::AlphaMode::fixed);
  CHECK(back->alpha == o.alpha);
  CHECK(back->initial_log_alpha == -1.5);
  REQUIRE(back->target_entropy.has_value());
  CHECK(*back->target_entropy == -0.75);
  CHECK_FALSE(back->twin_critics);
  CHECK(back->policy.log_std_min == -5);
  CHECK(back->policy.log_std_max == 1);
  CHECK(back->policy.log_prob == sac::rl::LogProbForm::exact);
  CHECK(back->products == sac::nn::Products::bfloat16);
  CHECK(back->adam_beta1 == 0.8);
  CHECK(back->adam_beta2 == 0.99);
  CHECK(back->adam_eps == 1e-6);
  CHECK(back->threads == 1);
  CHECK(sac::rl::options_text(*back) == text);
  // The defaults, and an unset target entropy, read back too.
  const sac::Expected<sac::rl::SacOptions> defaults =
      sac::rl::parse_options_text<sac::rl::SacOptions>(sac::rl::options_text(sac::rl::SacOptions{}));
  REQUIRE(defaults.has_value());
  CHECK_FALSE(defaults->target_entropy.has_value());
  CHECK(sac::rl::options_text(*defaults) == sac::rl::options_text(sac::rl::SacOptions{}));
}

TEST_CASE("TD3's (DDPG's) and PPO's options read back to the same text") {
  sac::rl::Td3Options t = sac::rl::ddpg_options();
  t.target_noise = 0.3;
  t.exploration_noise = 0.15;
  t.batch_size = 64;
  const sac::Expected<sac::rl::Td3Options> t_back = sac::rl::parse_options_text<sac::rl::Td3Options>(sac::rl::options_text(t));
  REQUIRE(t_back.has_value());
  CHECK(t_back->policy_delay == t.policy_delay);
  CHECK_FALSE(t_back->twin_critics);
  CHECK(t_back->target_noise == 0.3);
  CHECK(sac::rl::options_text(*t_back) == sac::rl::options_text(t));
  sac::rl::PpoOptions p;
  p.rollout_steps = 512;
  p.minibatch_size = 32;
  p.anneal_lr = false;
  p.target_kl = 0.02;
  p.normalize_rewards = false;
  const sac::Expected<sac::rl::PpoOptions> p_back = sac::rl::parse_options_text<sac::rl::PpoOptions>(sac::rl::options_text(p));
  REQUIRE(p_back.has_value());
  CHECK(p_back->rollout_steps == 512);
  CHECK_FALSE(p_back->anneal_lr);
  CHECK(p_back->target_kl == 0.02);
  CHECK(sac::rl::options_text(*p_back) == sac::rl::options_text(p));
}

TEST_CASE("changed_options names the saved fields that differ, in the text's order, and not threads") {
  const sac::rl::SacOptions defaults;
  CHECK(sac::rl::changed_options(defaults, defaults).empty());
  sac::rl::SacOptions other = defaults;
  other.threads = 2;
  CHECK(sac::rl::changed_options(defaults, other).empty());
  other.gamma = 0.9;
  other.actor_lr = 1e-3;
  other.target_entropy = -1.0;  // set to what "auto" means for A = 1 is still another text
  CHECK(sac::rl::changed_options(defaults, other) == std::vector<std::string>{"actor_lr", "gamma", "target_entropy"});
  CHECK(sac::rl::changed_options(defaults, unusual_sac()).size() == 18);  // every saved field
  sac::rl::PpoOptions p;
  sac::rl::PpoOptions q = p;
  q.normalize_rewards = false;
  CHECK(sac::rl::changed_options(p, q) == std::vector<std::string>{"normalize_rewards"});
}

TEST_CASE("fields a text does not name keep their defaults: the text of a checkpoint from before products and Adam were saved") {
  const std::string old_text =
      "actor_lr=0.001 critic_lr=0.001 alpha_lr=0.001 gamma=0.98999999999999999 tau=0.01 batch_size=100 alpha_mode=automatic "
      "alpha=0.20000000000000001 initial_log_alpha=0 target_entropy=auto twin_critics=false log_std_min=-20 log_std_max=2 log_prob=tutorial";
  const sac::Expected<sac::rl::SacOptions> o = sac::rl::parse_options_text<sac::rl::SacOptions>(old_text);
  REQUIRE(o.has_value());
  CHECK(o->actor_lr == 1e-3);
  CHECK(o->batch_size == 100);
  CHECK_FALSE(o->twin_critics);
  CHECK(o->products == sac::nn::Products::float32);
  CHECK(o->adam_beta2 == 0.999);
  CHECK(sac::rl::parse_options_text<sac::rl::SacOptions>("").has_value());  // all defaults
}

TEST_CASE("a text that options_text would not write is refused, naming the word or the field") {
  CHECK(refusal("gamma=0.9 tau") == "corrupt_data: options: 'tau' is not key=value");
  CHECK(refusal("gamma=0.9 policy_delay=2") == "corrupt_data: options: unknown key 'policy_delay'");  // TD3's, not SAC's
  CHECK(refusal("threads=2") == "corrupt_data: options: unknown key 'threads'");
  CHECK(refusal("batch_size=1.5") == "corrupt_data: options: batch_size has a bad value '1.5'");
  CHECK(refusal("batch_size=") == "corrupt_data: options: batch_size has a bad value ''");
  CHECK(refusal("batch_size=99999999999") == "corrupt_data: options: batch_size has a bad value '99999999999'");
  CHECK(refusal("gamma=0.9x") == "corrupt_data: options: gamma has a bad value '0.9x'");
  CHECK(refusal("twin_critics=yes") == "corrupt_data: options: twin_critics has a bad value 'yes'");
  CHECK(refusal("alpha_mode=auto") == "corrupt_data: options: alpha_mode has a bad value 'auto'");
  CHECK(refusal("log_prob=Exact") == "corrupt_data: options: log_prob has a bad value 'Exact'");
  CHECK(refusal("products=fp8") == "corrupt_data: options: products has a bad value 'fp8'");
  CHECK(refusal("tau=0.01 tau=0.02") == "corrupt_data: options: tau given twice");
  // The text comes from a file: what it quotes of it is printable (an escape sequence reached the terminal).
  CHECK(refusal("gamma=0.9\x1b[2J") == "corrupt_data: options: gamma has a bad value '0.9\\x1b[2J'");
  CHECK(refusal("\x1b]0;title\x07=1") == "corrupt_data: options: unknown key '\\x1b]0;title\\x07'");
  CHECK(refusal("\x9b" "2J") == "corrupt_data: options: '\\x9b2J' is not key=value");
  CHECK(refusal("twin_critics=" + std::string(1000, 'y')) ==
        "corrupt_data: options: twin_critics has a bad value '" + std::string(64, 'y') + "... (1000 bytes)'");
  // Well formed, but options no agent could be made with.
  CHECK(refusal("gamma=2") == "corrupt_data: options: gamma must be in [0, 1]");
  CHECK(refusal("tau=nan").find("corrupt_data: options: tau") == 0);
  CHECK(refusal("batch_size=0").find("corrupt_data: options: batch_size") == 0);
}

TEST_CASE("bfloat16 products read back on every build; whether this build can make the agent is create's to say") {
  const sac::Expected<sac::rl::SacOptions> o = sac::rl::parse_options_text<sac::rl::SacOptions>("gamma=0.9 products=bfloat16");
  REQUIRE(o.has_value());
  CHECK(o->products == sac::nn::Products::bfloat16);
  CHECK(o->validate().has_value() == sac::nn::bf16_gemm_available);
  // With float32 products in their place (sac eval --products float32), any build makes the agent.
  sac::rl::SacOptions f = *o;
  f.products = sac::nn::Products::float32;
  CHECK(f.validate().has_value());
  const sac::Expected<sac::rl::Td3Options> t = sac::rl::parse_options_text<sac::rl::Td3Options>("products=bfloat16");
  REQUIRE(t.has_value());
  CHECK(t->products == sac::nn::Products::bfloat16);
}

}  // namespace options_text_test
