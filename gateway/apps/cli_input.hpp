#pragma once
// The braccio CLI's input rules: numbers parsed strictly (the whole field, finite, named in the
// message), and a usage error's hint (the option or subcommand meant, for a typo).

#include <CLI/CLI.hpp>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace braccio::cli {

/// A usage error found after CLI11's parse (a value it cannot check): exit status 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// `text` as a number: all of it, finite ("12", "-0.5", "1e3"; not "12mm", "", "nan").
/// Throws UsageError "WHAT: 'TEXT' is not a number".
double parse_number(std::string_view text, const std::string& what);

/// For CLI11's numeric options: each value as parse_number takes it (CLI11's own conversion takes
/// "nan", "inf" and "1e999").
CLI::Validator finite_number();

/// Comma-separated numbers, each as parse_number.
std::vector<double> parse_numbers(std::string_view text, const std::string& what);

/// The word in `choices` nearest `word` (at most 2 edits, or `word` a prefix of it only), or
/// empty.
std::string nearest(std::string_view word, const std::vector<std::string>& choices);

/// For a parse error of `app` on argv: the first argument that is neither an option nor a
/// subcommand where it stands, said with the nearest one ("--pik is not an option of
/// pick-place: did you mean --pick?"); empty if every argument is known.
std::string unknown_argument_hint(const CLI::App& app, int argc, const char* const* argv);

}  // namespace braccio::cli
