// `sac plot`: the tutorial's exercise 1 figure (episode return smoothed over 10 episodes against
// environment steps) for one or more runs; runs named <name>-seed<k> form one curve, their mean
// with a band of one standard deviation. Renders PNG and SVG with gnuplot; the CSV is always there.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "config.hpp"

namespace sac_cli {
namespace {
namespace fs = std::filesystem;

struct Curve {
  std::vector<long long> steps;
  std::vector<double> smoothed;
};

bool read_curve(const fs::path& dir, int smooth, Curve& curve) {
  std::ifstream in(dir / "metrics.csv");
  if (!in) return false;
  std::string line;
  std::vector<double> window;
  while (std::getline(in, line)) {
    if (line.rfind("episode,", 0) != 0) continue;
    std::stringstream ss(line.substr(8));
    std::string step, ret;
    std::getline(ss, step, ',');
    std::getline(ss, ret, ',');
    window.push_back(std::stod(ret));
    if (int(window.size()) > smooth) window.erase(window.begin());
    double mean = 0;
    for (double r : window) mean += r / double(window.size());
    curve.steps.push_back(std::stoll(step));
    curve.smoothed.push_back(mean);
  }
  return !curve.steps.empty();
}

std::string group_name(const fs::path& dir) {
  static const std::regex seed("-seed[0-9]+$");
  return std::regex_replace(fs::path(dir).lexically_normal().filename().string().empty()
                                ? fs::path(dir).lexically_normal().parent_path().filename().string()
                                : fs::path(dir).lexically_normal().filename().string(),
                            seed, "");
}
}  // namespace

int run_plot(const std::vector<std::string>& runs, const std::string& out, int smooth, const std::string& title) {
  std::map<std::string, std::vector<Curve>> groups;
  for (const std::string& r : runs) {
    Curve c;
    if (!read_curve(r, smooth, c)) {
      std::fprintf(stderr, "sac plot: %s/metrics.csv has no episodes\n", r.c_str());
      return 1;
    }
    groups[group_name(r)].push_back(std::move(c));
  }
  // Sample every curve of a group on a common step grid; mean and std where all have started.
  std::ofstream dat(out + ".dat");
  dat << "# step mean std  (return smoothed over " << smooth << " episodes), one block per curve\n";
  std::vector<std::string> names;
  for (const auto& [name, curves] : groups) {
    long long last = 0;
    for (const Curve& c : curves) last = std::max(last, c.steps.back());
    const long long grid = std::max<long long>(1, last / 200);
    dat << "# " << name << " (" << curves.size() << " run" << (curves.size() > 1 ? "s" : "") << ")\n";
    for (long long s = grid; s <= last; s += grid) {
      std::vector<double> values;
      for (const Curve& c : curves) {
        auto it = std::upper_bound(c.steps.begin(), c.steps.end(), s);
        if (it == c.steps.begin()) break;
        values.push_back(c.smoothed[std::size_t(it - c.steps.begin() - 1)]);
      }
      if (values.size() != curves.size()) continue;
      double mean = 0, var = 0;
      for (double v : values) mean += v / double(values.size());
      for (double v : values) var += (v - mean) * (v - mean) / double(values.size());
      dat << s << ' ' << mean << ' ' << std::sqrt(var) << '\n';
    }
    dat << "\n\n";
    names.push_back(name + (curves.size() > 1 ? " (" + std::to_string(curves.size()) + " seeds)" : ""));
  }
  dat.close();
  if (std::system("command -v gnuplot >/dev/null 2>&1") != 0) {
    std::fprintf(stderr, "sac plot: gnuplot not found (Debian: apt-get install gnuplot-nox); the data is in %s.dat and the runs' metrics.csv\n",
                 out.c_str());
    return 1;
  }
  std::ofstream gp(out + ".gp");
  gp << "set title \"" << title << "\" noenhanced\nset xlabel \"environment steps\"\nset ylabel \"episode return (mean of last "
     << smooth << ")\"\nset key bottom right noenhanced\nset grid\nset style fill transparent solid 0.2 noborder\n";
  for (const char* term : {"pngcairo size 960,600", "svg size 960,600 dynamic"}) {
    gp << "set terminal " << term << "\nset output \"" << out << (std::string(term).rfind("png", 0) == 0 ? ".png" : ".svg") << "\"\nplot ";
    for (std::size_t i = 0; i < names.size(); ++i) {
      gp << (i ? ", " : "") << "\"" << out << ".dat\" index " << i << " using 1:($2-$3):($2+$3) with filledcurves lc " << i + 1
         << " notitle, \"\" index " << i << " using 1:2 with lines lw 2 lc " << i + 1 << " title \"" << names[i] << "\"";
    }
    gp << "\n";
  }
  gp.close();
  const std::string cmd = "gnuplot \"" + out + ".gp\"";
  if (std::system(cmd.c_str()) != 0) {
    std::fprintf(stderr, "sac plot: gnuplot failed on %s.gp\n", out.c_str());
    return 1;
  }
  std::printf("wrote %s.png and %s.svg\n", out.c_str(), out.c_str());
  return 0;
}

}  // namespace sac_cli
