// The private extension module adaptmpc._cpu, compiled for the
// architecture's baseline so that it runs on any CPU of it: which
// instruction sets this CPU (and its operating system) supports, and which
// each built variant of the core needs, for adaptmpc._core to choose one
// before loading it (a variant whose instructions the CPU lacks would end
// the process at its first such instruction, not raise).
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>
#include <vector>

namespace py = pybind11;

namespace {

std::vector<std::string> cpu_features() {
  std::vector<std::string> out;
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  // The names of cmake/variants.cmake's ADAPTMPC_X86_FEATURES. GCC's and
  // Clang's checks include the operating system's support for the wider
  // registers (XGETBV), not only CPUID.
#define ADAPTMPC_FEATURE(name) \
  if (__builtin_cpu_supports(name)) out.emplace_back(name)
  ADAPTMPC_FEATURE("sse3");
  ADAPTMPC_FEATURE("ssse3");
  ADAPTMPC_FEATURE("sse4.1");
  ADAPTMPC_FEATURE("sse4.2");
  ADAPTMPC_FEATURE("popcnt");
  ADAPTMPC_FEATURE("avx");
  ADAPTMPC_FEATURE("avx2");
  ADAPTMPC_FEATURE("fma");
  ADAPTMPC_FEATURE("bmi");
  ADAPTMPC_FEATURE("bmi2");
  ADAPTMPC_FEATURE("avx512f");
  ADAPTMPC_FEATURE("avx512vl");
  ADAPTMPC_FEATURE("avx512bw");
  ADAPTMPC_FEATURE("avx512dq");
  ADAPTMPC_FEATURE("avx512cd");
#undef ADAPTMPC_FEATURE
#endif
  return out;
}

// "variant:feature,feature|variant:|" -> {variant: [features]}
py::dict parse_table(const std::string& table) {
  py::dict out;
  std::size_t start = 0;
  while (start < table.size()) {
    std::size_t end = table.find('|', start);
    if (end == std::string::npos) end = table.size();
    const std::string entry = table.substr(start, end - start);
    const std::size_t colon = entry.find(':');
    if (colon != std::string::npos) {
      py::list features;
      const std::string list = entry.substr(colon + 1);
      std::size_t s = 0;
      while (s < list.size()) {
        std::size_t e = list.find(',', s);
        if (e == std::string::npos) e = list.size();
        if (e > s) features.append(list.substr(s, e - s));
        s = e + 1;
      }
      out[py::str(entry.substr(0, colon))] = features;
    }
    start = end + 1;
  }
  return out;
}

}  // namespace

#ifndef ADAPTMPC_VARIANT_TABLE
#define ADAPTMPC_VARIANT_TABLE ""
#endif

PYBIND11_MODULE(_cpu, m) {
  m.doc() = "The CPU's instruction sets and those each built variant of adaptmpc's core needs";
  m.def("features", &cpu_features,
        "The x86 instruction sets this CPU and its operating system support, among those the core's variants "
        "may need (empty on other architectures).");
  m.attr("variants") = parse_table(ADAPTMPC_VARIANT_TABLE);
}
