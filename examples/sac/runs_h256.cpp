// `sac train` and `sac eval` at hidden sizes (256, 256): the agent's instantiations for every task.
#include "runs.hpp"

namespace sac_cli {

int train_h256(const RunConfig& c) { return runs::train_hidden<sac::nn::Hidden<256, 256>>(c); }

int eval_h256(const EvalConfig& e, const sac::TensorFile& checkpoint) {
  return runs::eval_hidden<sac::nn::Hidden<256, 256>>(e, checkpoint);
}

}  // namespace sac_cli
