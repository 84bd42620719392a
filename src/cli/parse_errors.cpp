#include "parse_errors.hpp"

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

namespace fogcal::cli {

namespace {

/// Optimal string alignment distance (a transposition counts one edit: "--bnech" is 1 from
/// "--bench").
std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i)
    for (std::size_t j = 1; j <= b.size(); ++j) {
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  return d[a.size()][b.size()];
}

/// "; did you mean 'X'?" for the candidate nearest `given`, if near enough to be a typo.
std::string nearest(const std::string& given, const std::vector<std::string>& candidates) {
  std::string best;
  std::size_t best_distance = std::string::npos;
  for (const std::string& c : candidates) {
    const std::size_t d = edit_distance(given, c);
    if (d < best_distance) best = c, best_distance = d;
  }
  const std::size_t near = std::max<std::size_t>(2, given.size() / 3);
  return best_distance <= near ? "; did you mean '" + best + "'?" : "";
}

/// "fogcal run" for the subcommand `app`.
std::string command_name(const CLI::App* app) {
  std::string name;
  for (const CLI::App* a = app; a && a->get_parent(); a = a->get_parent()) name = " " + a->get_name() + name;
  return "fogcal" + name;  // the root is named by argv[0]; messages say fogcal
}

/// The deepest subcommand the parse reached.
const CLI::App* active(const CLI::App& app) {
  const CLI::App* at = &app;
  for (;;) {
    const auto subs = at->get_subcommands();
    if (subs.empty()) return at;
    at = subs.front();
  }
}

std::vector<std::string> option_names(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::Option* o : app.get_options()) {
    for (const std::string& n : o->get_lnames()) names.push_back("--" + n);
    for (const std::string& n : o->get_snames()) names.push_back("-" + n);
  }
  return names;
}

std::vector<std::string> subcommand_names(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::App* s : app.get_subcommands([](const CLI::App*) { return true; })) names.push_back(s->get_name());
  return names;
}

std::string join(const std::vector<std::string>& items) {
  std::string out;
  for (const std::string& s : items) out += (out.empty() ? "" : ", ") + s;
  return out;
}

}  // namespace

int report_parse_error(const CLI::App& app, const CLI::ParseError& e) {
  if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e);  // --help, --version
  const CLI::App* cmd = active(app);
  const std::string name = command_name(cmd);
  std::string line;
  // What was not understood comes first: a typo often makes a required option look missing.
  for (const std::string& item : cmd->remaining()) {
    if (item.size() > 1 && item[0] == '-') {
      const std::string option = item.substr(0, item.find('='));
      line = "unknown option '" + option + "'" + nearest(option, option_names(*cmd));
    } else if (!subcommand_names(*cmd).empty()) {
      line = "unknown subcommand '" + item + "'" + nearest(item, subcommand_names(*cmd)) + " (subcommands: " +
             join(subcommand_names(*cmd)) + ")";
    } else {
      line = "unexpected argument '" + item + "'";
    }
    break;
  }
  if (line.empty()) {
    line = e.what();
    if (cmd->get_subcommands().empty() && !subcommand_names(*cmd).empty() && e.get_name() == "RequiredError")
      line = "a subcommand is required: one of " + join(subcommand_names(*cmd));
  }
  std::fprintf(stderr, "%s: %s (%s --help)\n", name.c_str(), line.c_str(), name.c_str());
  return 2;
}

}  // namespace fogcal::cli
