// Test support: each invalid setting of an options struct must be refused, by validate() and by
// the agent's create(), with an invalid_options error whose detail names the field.
#pragma once
#include <doctest/doctest.h>

#include <functional>
#include <string>
#include <vector>

import sac.core;

namespace sac::test {

/// One invalid setting: the text the error must contain (the field's name) and the change that
/// makes the default options invalid.
template <class Options>
struct InvalidOption {
  const char* field;                    ///< must appear in the error's detail
  std::function<void(Options&)> change;  ///< applied to default options
};

/// Checks that the defaults validate, and that each case's options fail validate() and
/// `create(options)` (an Expected) with invalid_options naming the field.
template <class Options, class Create>
void check_invalid_options(const std::vector<InvalidOption<Options>>& cases, Create&& create) {
  CHECK(Options{}.validate().has_value());
  for (const InvalidOption<Options>& c : cases) {
    Options o;
    c.change(o);
    CAPTURE(c.field);
    const auto valid = o.validate();
    REQUIRE_FALSE(valid.has_value());
    CHECK(valid.error().code == sac::ErrorCode::invalid_options);
    CHECK(valid.error().detail.find(c.field) != std::string::npos);
    const auto made = create(o);
    REQUIRE_FALSE(made.has_value());
    CHECK(made.error().code == sac::ErrorCode::invalid_options);
    CHECK(made.error().detail.find(c.field) != std::string::npos);
  }
}

/// For options asking for bfloat16 products: true when this build can run them (and they
/// validate); otherwise checks that validate() refuses them with an error naming `products`, and
/// returns false, for the caller to stop there.
template <class Options>
bool bf16_options_usable(const Options& bf16, bool available) {
  const auto valid = bf16.validate();
  if (available) {
    CHECK(valid.has_value());
    return true;
  }
  REQUIRE_FALSE(valid.has_value());
  CHECK(valid.error().code == sac::ErrorCode::invalid_options);
  CHECK(valid.error().detail.find("products") != std::string::npos);
  return false;
}

}  // namespace sac::test
