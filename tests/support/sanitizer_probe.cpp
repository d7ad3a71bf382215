// Built only under AddressSanitizer (tests/CMakeLists.txt): a deliberate read one past a vector's
// end, so that the test can check the sanitizer's report names this function, file and line. A
// report with bare addresses means llvm-symbolizer-19 is missing (scripts/setup installs llvm-19).
#include <vector>

[[gnu::noinline]] int overflow_by_one(const std::vector<int>& v) { return v.data()[v.size()]; }

int main(int argc, char**) {
  const std::vector<int> v(std::size_t(2 + argc));
  return overflow_by_one(v);
}
