// The options of SAC, TD3/DDPG and PPO as one line of `key=value` words, the text a checkpoint
// keeps in its "options" entry, and read back from it. Each struct's saved fields are named once,
// in for_each_option, for writing and reading alike; a double is written with 17 significant
// digits, so it reads back to the same bits.
module;
#include <algorithm>
#include <charconv>
#include <concepts>
#include <cstdio>
#include <optional>
#include <functional>
#include <set>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <vector>

export module sac.rl:options_text;

import sac.core;
import sac.nn;
import :policy;
import :options;
import :td3;
import :ppo;

export namespace sac::rl {

namespace detail {
/// Calls f(key, field) for each saved field of SAC's options. `threads` is not saved: it changes
/// how an update runs, not what it computes.
template <class O, class F>
  requires std::same_as<std::remove_const_t<O>, SacOptions>
void for_each_option(O& o, F&& f) {
  f("actor_lr", o.actor_lr);
  f("critic_lr", o.critic_lr);
  f("alpha_lr", o.alpha_lr);
  f("gamma", o.gamma);
  f("tau", o.tau);
  f("batch_size", o.batch_size);
  f("alpha_mode", o.alpha_mode);
  f("alpha", o.alpha);
  f("initial_log_alpha", o.initial_log_alpha);
  f("target_entropy", o.target_entropy);
  f("twin_critics", o.twin_critics);
  f("log_std_min", o.policy.log_std_min);
  f("log_std_max", o.policy.log_std_max);
  f("log_prob", o.policy.log_prob);
  f("products", o.products);
  f("adam_beta1", o.adam_beta1);  // saved since the thirty-seventh session; older files read the defaults
  f("adam_beta2", o.adam_beta2);
  f("adam_eps", o.adam_eps);
}
/// The same for TD3's (and DDPG's) options.
template <class O, class F>
  requires std::same_as<std::remove_const_t<O>, Td3Options>
void for_each_option(O& o, F&& f) {
  f("actor_lr", o.actor_lr);
  f("critic_lr", o.critic_lr);
  f("gamma", o.gamma);
  f("tau", o.tau);
  f("batch_size", o.batch_size);
  f("policy_delay", o.policy_delay);
  f("target_noise", o.target_noise);
  f("target_noise_clip", o.target_noise_clip);
  f("exploration_noise", o.exploration_noise);
  f("twin_critics", o.twin_critics);
  f("adam_beta1", o.adam_beta1);
  f("adam_beta2", o.adam_beta2);
  f("adam_eps", o.adam_eps);
  f("products", o.products);
}
/// The same for PPO's options.
template <class O, class F>
  requires std::same_as<std::remove_const_t<O>, PpoOptions>
void for_each_option(O& o, F&& f) {
  f("lr", o.lr);
  f("anneal_lr", o.anneal_lr);
  f("gamma", o.gamma);
  f("gae_lambda", o.gae_lambda);
  f("rollout_steps", o.rollout_steps);
  f("minibatch_size", o.minibatch_size);
  f("epochs", o.epochs);
  f("clip_coef", o.clip_coef);
  f("clip_value_loss", o.clip_value_loss);
  f("ent_coef", o.ent_coef);
  f("vf_coef", o.vf_coef);
  f("max_grad_norm", o.max_grad_norm);
  f("target_kl", o.target_kl);
  f("normalize_advantages", o.normalize_advantages);
  f("initial_log_std", o.initial_log_std);
  f("normalize_observations", o.normalize_observations);
  f("normalize_rewards", o.normalize_rewards);
  f("observation_clip", o.observation_clip);
  f("reward_clip", o.reward_clip);
  f("adam_beta1", o.adam_beta1);
  f("adam_beta2", o.adam_beta2);
  f("adam_eps", o.adam_eps);
}

/// A double as %.17g, which reads back to the same bits.
inline std::string g17(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return std::string(buf);
}

/// One field's value as its word in the text.
inline std::string option_word(double x) { return g17(x); }
inline std::string option_word(int x) { return std::to_string(x); }
inline std::string option_word(bool x) { return x ? "true" : "false"; }
inline std::string option_word(AlphaMode m) { return m == AlphaMode::automatic ? "automatic" : "fixed"; }
inline std::string option_word(const std::optional<double>& x) { return x ? g17(*x) : "auto"; }
inline std::string option_word(LogProbForm f) { return f == LogProbForm::tutorial ? "tutorial" : "exact"; }
inline std::string option_word(nn::Products p) { return std::string(nn::products_name(p)); }

/// Reads a field's word back: false (and `x` unchanged) when the word is not one option_word writes.
inline bool read_option_word(std::string_view w, double& x) {
  double v = 0;
  const auto [end, ec] = std::from_chars(w.data(), w.data() + w.size(), v);
  if (ec != std::errc{} || end != w.data() + w.size() || w.empty()) return false;
  x = v;
  return true;
}
inline bool read_option_word(std::string_view w, int& x) {
  int v = 0;
  const auto [end, ec] = std::from_chars(w.data(), w.data() + w.size(), v);
  if (ec != std::errc{} || end != w.data() + w.size() || w.empty()) return false;
  x = v;
  return true;
}
inline bool read_option_word(std::string_view w, bool& x) {
  if (w != "true" && w != "false") return false;
  x = w == "true";
  return true;
}
inline bool read_option_word(std::string_view w, AlphaMode& m) {
  if (w != "automatic" && w != "fixed") return false;
  m = w == "automatic" ? AlphaMode::automatic : AlphaMode::fixed;
  return true;
}
inline bool read_option_word(std::string_view w, std::optional<double>& x) {
  if (w == "auto") {
    x.reset();
    return true;
  }
  double v = 0;
  if (!read_option_word(w, v)) return false;
  x = v;
  return true;
}
inline bool read_option_word(std::string_view w, LogProbForm& f) {
  if (w != "tutorial" && w != "exact") return false;
  f = w == "tutorial" ? LogProbForm::tutorial : LogProbForm::exact;
  return true;
}
inline bool read_option_word(std::string_view w, nn::Products& p) {
  const std::optional<nn::Products> q = nn::parse_products(w);
  if (q) p = *q;
  return q.has_value();
}

/// The options structs a checkpoint holds the text of.
template <class O>
concept SavedOptions = std::same_as<O, SacOptions> || std::same_as<O, Td3Options> || std::same_as<O, PpoOptions>;
}  // namespace detail

/// The options as the one line a checkpoint's "options" entry holds: "actor_lr=0.00029999999999999997
/// critic_lr=... products=float32", each saved field once, in a fixed order.
template <detail::SavedOptions O>
[[nodiscard]] std::string options_text(const O& o) {
  std::string text;
  detail::for_each_option(o, [&](const char* key, const auto& field) {
    text += (text.empty() ? "" : " ") + std::string(key) + "=" + detail::option_word(field);
  });
  return text;
}

/// Reads options_text's line back. Fields it does not name keep their defaults (older checkpoints
/// saved fewer); `threads` is 1. A word that is not key=value, a key that is not a saved field of O
/// or given twice, a value of the wrong kind and options that fail O's validate() are corrupt_data
/// Errors that name the word or the field; bfloat16 products are read on every build (validate()
/// refuses them where the build lacks AVX512-BF16, and so does making an agent with them).
template <detail::SavedOptions O>
[[nodiscard]] Expected<O> parse_options_text(std::string_view text) {
  O o{};
  std::set<std::string, std::less<>> seen;
  std::size_t at = 0;
  while (at < text.size()) {
    if (text[at] == ' ') {
      ++at;
      continue;
    }
    const std::size_t end = std::min(text.find(' ', at), text.size());
    const std::string_view word = text.substr(at, end - at);
    at = end;
    const std::size_t eq = word.find('=');
    if (eq == std::string_view::npos) return fail(ErrorCode::corrupt_data, "options: '" + printable(word) + "' is not key=value");
    const std::string_view key = word.substr(0, eq), value = word.substr(eq + 1);
    bool known = false, read = false;
    detail::for_each_option(o, [&](const char* name, auto& field) {
      if (key == name) {
        known = true;
        read = detail::read_option_word(value, field);
      }
    });
    if (!known) return fail(ErrorCode::corrupt_data, "options: unknown key '" + printable(key) + "'");
    if (!read) return fail(ErrorCode::corrupt_data, "options: " + std::string(key) + " has a bad value '" + printable(value) + "'");
    if (!seen.emplace(key).second) return fail(ErrorCode::corrupt_data, "options: " + std::string(key) + " given twice");
  }
  // Options no agent could be made with are corrupt. Products this build cannot run are not: the
  // file says what it was trained with, and Agent::create refuses them (a caller can choose others).
  O valid_anywhere = o;
  if constexpr (requires { valid_anywhere.products; }) valid_anywhere.products = nn::Products::float32;
  if (Expected<void> valid = valid_anywhere.validate(); !valid) return fail(ErrorCode::corrupt_data, "options: " + valid.error().detail);
  return o;
}

/// The keys of the saved fields in which `a` and `b` differ (as options_text writes them; so
/// `threads` is never one), in options_text's order; empty when they are the same.
template <detail::SavedOptions O>
[[nodiscard]] std::vector<std::string> changed_options(const O& a, const O& b) {
  std::vector<std::string> words_of_a, changed;
  detail::for_each_option(a, [&](const char*, const auto& field) { words_of_a.push_back(detail::option_word(field)); });
  std::size_t i = 0;
  detail::for_each_option(b, [&](const char* key, const auto& field) {
    if (detail::option_word(field) != words_of_a[i++]) changed.emplace_back(key);
  });
  return changed;
}

}  // namespace sac::rl
