#include "cli_input.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>

namespace braccio::cli {

double parse_number(std::string_view text, const std::string& what) {
  std::string_view t = text;
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);  // from_chars takes no '+'
  double value = 0.0;
  const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), value);
  if (t.empty() || ec != std::errc() || end != t.data() + t.size() || !std::isfinite(value))
    throw UsageError(what + ": '" + std::string(text) + "' is not a number");
  return value;
}

CLI::Validator finite_number() {
  return CLI::Validator(
      [](std::string& value) -> std::string {
        try {
          parse_number(value, "");
        } catch (const UsageError&) {
          return "'" + value + "' is not a finite number";
        }
        return {};
      },
      "NUMBER");
}

std::vector<double> parse_numbers(std::string_view text, const std::string& what) {
  std::vector<double> out;
  for (std::size_t begin = 0;;) {
    const std::size_t comma = text.find(',', begin);
    out.push_back(parse_number(text.substr(begin, comma - begin), what));
    if (comma == std::string_view::npos) return out;
    begin = comma + 1;
  }
}

namespace {

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

// The long option names of `app` and of the apps above it ("--pick", "--host").
std::vector<std::string> option_names(const CLI::App* app) {
  std::vector<std::string> names;
  for (; app != nullptr; app = app->get_parent()) {
    for (const CLI::Option* o : app->get_options()) {
      for (const std::string& n : o->get_lnames()) names.push_back("--" + n);
    }
  }
  return names;
}

}  // namespace

std::string nearest(std::string_view word, const std::vector<std::string>& choices) {
  std::string best;
  std::size_t best_distance = 3;
  int prefixed = 0;
  std::string prefix_of;
  for (const std::string& c : choices) {
    const std::size_t d = edit_distance(word, c);
    if (d < best_distance) {
      best_distance = d;
      best = c;
    }
    if (c.size() > word.size() && c.compare(0, word.size(), word) == 0) {
      ++prefixed;
      prefix_of = c;
    }
  }
  if (!best.empty()) return best;
  return prefixed == 1 ? prefix_of : std::string();
}

std::string unknown_argument_hint(const CLI::App& app, int argc, const char* const* argv) {
  const CLI::App* at = &app;  // the subcommand the arguments so far have chosen
  std::string path = "braccio";
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--") break;
    if (arg.rfind("--", 0) == 0) {
      const std::string name = arg.substr(0, arg.find('='));
      const std::vector<std::string> names = option_names(at);
      if (std::find(names.begin(), names.end(), name) != names.end()) {
        // Its value, if it takes one and it is not given with '='.
        const CLI::Option* o = nullptr;
        for (const CLI::App* a = at; a && !o; a = a->get_parent()) o = a->get_option_no_throw(name);
        if (o && o->get_type_size() != 0 && name == arg) ++i;
        continue;
      }
      const std::string meant = nearest(name, names);
      return name + " is not an option of " + path +
             (meant.empty() ? "" : ": did you mean " + meant + "?");
    }
    if (arg.rfind('-', 0) == 0) continue;  // a short flag or a negative number
    std::vector<std::string> subcommands;
    const CLI::App* chosen = nullptr;
    for (const CLI::App* s : at->get_subcommands({})) {
      subcommands.push_back(s->get_name());
      if (s->get_name() == arg) chosen = s;
    }
    if (chosen) {
      at = chosen;
      path += " " + arg;
      continue;
    }
    // A positional argument of `at`, or a subcommand misspelt where one is required.
    if (!subcommands.empty() && at->get_require_subcommand_min() > 0) {
      const std::string meant = nearest(arg, subcommands);
      return "'" + arg + "' is not a subcommand of " + path +
             (meant.empty() ? "" : ": did you mean " + meant + "?");
    }
  }
  return {};
}

}  // namespace braccio::cli
