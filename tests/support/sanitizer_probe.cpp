// Built only under AddressSanitizer and UBSan (tests/CMakeLists.txt). With no argument: a
// deliberate read one past a vector's end, so that the test can check the sanitizer's report names
// this function, file and line (a report with bare addresses means llvm-symbolizer-19 is missing:
// scripts/setup installs llvm-19). With the argument `misaligned`: a float read through a pointer
// one byte off its alignment, which UBSan's alignment check must report (the preset turns off
// UBSan's object-size check only, and this shows the rest still runs).
#include <cstring>
#include <vector>

[[gnu::noinline]] int overflow_by_one(const std::vector<int>& v) { return v.data()[v.size()]; }

[[gnu::noinline]] float misaligned_read(const unsigned char* bytes) {
  return *reinterpret_cast<const float*>(bytes + 1);  // undefined: bytes + 1 is not float-aligned
}

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "misaligned") == 0) {
    alignas(float) unsigned char bytes[2 * sizeof(float)] = {};
    return int(misaligned_read(bytes));
  }
  const std::vector<int> v(std::size_t(2 + argc));
  return overflow_by_one(v);
}
