// `sac train` and `sac eval` at hidden sizes (64, 64): the agent's instantiations for every task.
#include "runs.hpp"

namespace sac_cli {

int train_h64(const RunConfig& c) { return runs::train_hidden<sac::nn::Hidden<64, 64>>(c); }

int eval_h64(const EvalConfig& e, const sac::TensorFile& checkpoint) {
  return runs::eval_hidden<sac::nn::Hidden<64, 64>>(e, checkpoint);
}

}  // namespace sac_cli
