// Regression replay: runs a fuzz target's LLVMFuzzerTestOneInput, built without libFuzzer, on
// every file of the directories given (the seed corpus and the regressions), so that every
// seed and every crash ever found runs in the normal and the sanitizer test suites.
//   fuzz_replay_<target> DIR|FILE...    exit 0: all ran; a failed invariant aborts the run.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  std::size_t inputs = 0;
  for (int a = 1; a < argc; ++a) {
    const fs::path dir(argv[a]);
    if (!fs::exists(dir)) continue;  // no regressions yet for this target
    std::vector<fs::path> files;
    if (fs::is_regular_file(dir)) files.push_back(dir);  // one input, e.g. a crash to debug
    else for (const auto& entry : fs::recursive_directory_iterator(dir)) {
      if (entry.is_regular_file() && entry.path().filename().string()[0] != '.') {
        files.push_back(entry.path());
      }
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& file : files) {
      std::ifstream in(file, std::ios::binary);
      if (!in) {
        std::fprintf(stderr, "fuzz replay: cannot read '%s'\n", file.c_str());
        return 2;
      }
      const std::vector<char> bytes{std::istreambuf_iterator<char>(in),
                                    std::istreambuf_iterator<char>()};
      std::printf("%s (%zu bytes)\n", file.c_str(), bytes.size());
      std::fflush(stdout);  // the input a failure belongs to is the last line printed
      LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
      ++inputs;
    }
  }
  if (inputs == 0) {
    std::fprintf(stderr, "fuzz replay: no inputs found (a target needs a seed corpus)\n");
    return 1;
  }
  std::printf("fuzz replay: %zu inputs ran\n", inputs);
  return 0;
}
