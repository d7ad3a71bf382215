// `sac train` and `sac eval` at hidden sizes (64, 64): the agent's instantiations for every task.
#include "runs.hpp"

namespace sac_cli {

int train_h64(const RunConfig& c) { return runs::train_hidden<sac::nn::Hidden<64, 64>>(c); }

int eval_h64(const std::string& env, const std::string& path, int episodes, std::uint64_t seed, bool quiet) {
  return runs::eval_hidden<sac::nn::Hidden<64, 64>>(env, path, episodes, seed, quiet);
}

}  // namespace sac_cli
