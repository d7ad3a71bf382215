// `sac plot`: the tutorial's exercise 1 figure (episode return smoothed over 10 episodes against
// environment steps) for one or more runs; runs named <name>-seed<k> form one curve, their mean
// with a band of one standard deviation. Renders PNG and SVG with gnuplot; the CSV is always there.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <string>
#include <system_error>
#include <vector>

#include "config.hpp"

namespace sac_cli {
namespace {
namespace fs = std::filesystem;

struct Curve {
  std::vector<long long> steps;
  std::vector<double> smoothed;
};

// Reads the episode rows of dir/metrics.csv into `curve`; false with `why` set when the file is
// missing, has no episode, or holds a row whose step or return is not a number.
bool read_curve(const fs::path& dir, int smooth, Curve& curve, std::string& why) {
  const fs::path path = dir / "metrics.csv";
  std::ifstream in(path);
  if (!in) {
    why = "cannot read " + path.string();
    return false;
  }
  std::string line;
  std::vector<double> window;
  for (long long number = 1; std::getline(in, line); ++number) {
    if (line.rfind("episode,", 0) != 0) continue;
    const char* const first = line.c_str() + 8;
    const char* const last = line.c_str() + line.size();
    long long step = 0;
    const auto [comma, ec] = std::from_chars(first, last, step);
    char* end = nullptr;
    const double ret = ec == std::errc{} && comma != last && *comma == ',' ? std::strtod(comma + 1, &end) : NAN;
    if (end == nullptr || end == comma + 1 || (*end != ',' && *end != '\0') || !std::isfinite(ret)) {
      why = path.string() + ":" + std::to_string(number) + ": not an episode row (step,return,...): " + sac::printable(line);
      return false;
    }
    window.push_back(ret);
    if (int(window.size()) > smooth) window.erase(window.begin());
    double mean = 0;
    for (double r : window) mean += r / double(window.size());
    curve.steps.push_back(step);
    curve.smoothed.push_back(mean);
  }
  if (in.bad()) {  // e.g. a directory by that name, which opens and then fails its first read
    why = "cannot read " + path.string();
    return false;
  }
  if (curve.steps.empty()) why = path.string() + " has no episodes";
  return !curve.steps.empty();
}

// s in single quotes, for the shell (a ' becomes '\'') and for gnuplot (a ' becomes ''): no
// character of a path or a title is then read as syntax.
std::string shell_quoted(const std::string& s) {
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}
// Whether c is an ASCII control character (a newline, a tab, DEL, ...).
bool is_control(char c) {
  const auto byte = static_cast<unsigned char>(c);
  return byte < 0x20 || byte == 0x7f;
}
// s with each control character written by `format` (one conversion of its code) and each other
// character by other(c).
template <class Other>
std::string replace_controls(const std::string& s, const char* format, Other other) {
  std::string r;
  for (char ch : s) {
    if (is_control(ch)) {
      char code[16];
      std::snprintf(code, sizeof code, format, unsigned(static_cast<unsigned char>(ch)));
      r += code;
    } else {
      r += other(ch);
    }
  }
  return r;
}
// s as a gnuplot string: in single quotes ('' for a '), where gnuplot substitutes nothing; a
// control character, which a single-quoted string cannot hold (a newline ends the command), is
// joined in as a double-quoted octal escape: 'a'."\012".'b', in parentheses. So a run folder or
// --out path whose name holds a newline still names its file exactly.
std::string gnuplot_quoted(const std::string& s) {
  const std::string q =
      "'" + replace_controls(s, "'.\"\\%03o\".'", [](char ch) { return ch == '\'' ? std::string("''") : std::string(1, ch); }) + "'";
  return std::any_of(s.begin(), s.end(), is_control) ? "(" + q + ")" : q;
}
// s on one line, for a comment of the .dat file: a control character becomes \xNN (a newline
// would end the comment and start a line of data).
std::string one_line(const std::string& s) {
  return replace_controls(s, "\\x%02x", [](char ch) { return std::string(1, ch); });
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
    std::string why;
    if (!read_curve(r, smooth, c, why)) {
      std::fprintf(stderr, "sac plot: %s\n", why.c_str());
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
    dat << "# " << one_line(name) << " (" << curves.size() << " run" << (curves.size() > 1 ? "s" : "") << ")\n";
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
  if (!dat) {
    std::fprintf(stderr, "sac plot: cannot write %s.dat\n", out.c_str());
    return 1;
  }
  if (std::system("command -v gnuplot >/dev/null 2>&1") != 0) {
    std::fprintf(stderr, "sac plot: gnuplot not found (Debian: apt-get install gnuplot-nox); the data is in %s.dat and the runs' metrics.csv\n",
                 out.c_str());
    return 1;
  }
  std::ofstream gp(out + ".gp");
  gp << "set title " << gnuplot_quoted(title) << " noenhanced\nset xlabel \"environment steps\"\nset ylabel \"episode return (mean of last "
     << smooth << ")\"\nset key bottom right noenhanced\nset grid\nset style fill transparent solid 0.2 noborder\n";
  for (const char* term : {"pngcairo size 960,600", "svg size 960,600 dynamic"}) {
    gp << "set terminal " << term << "\nset output " << gnuplot_quoted(out + (std::string(term).rfind("png", 0) == 0 ? ".png" : ".svg"))
       << "\nplot ";
    for (std::size_t i = 0; i < names.size(); ++i) {
      gp << (i ? ", " : "") << gnuplot_quoted(out + ".dat") << " index " << i << " using 1:($2-$3):($2+$3) with filledcurves lc " << i + 1
         << " notitle, '' index " << i << " using 1:2 with lines lw 2 lc " << i + 1 << " title " << gnuplot_quoted(names[i]);
    }
    gp << "\n";
  }
  gp.close();
  if (!gp) {
    std::fprintf(stderr, "sac plot: cannot write %s.gp\n", out.c_str());
    return 1;
  }
  const std::string cmd = "gnuplot " + shell_quoted(out + ".gp");
  if (std::system(cmd.c_str()) != 0) {
    std::fprintf(stderr, "sac plot: gnuplot failed on %s.gp\n", out.c_str());
    return 1;
  }
  std::printf("wrote %s.png and %s.svg\n", out.c_str(), out.c_str());
  return 0;
}

}  // namespace sac_cli
