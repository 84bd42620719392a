#pragma once
// What every TOML input file reader shares (plan files, bench files): one-line errors
// "FILE:LINE: field: what" and the unknown-key check. Private to src/bench.

#include <toml++/toml.h>

#include <set>
#include <sstream>
#include <string>

#include "fogcal/bench/input_error.hpp"

namespace fogcal::bench::detail {

class TomlReader {
 public:
  explicit TomlReader(std::string source) : source_(std::move(source)) {}

  /// The file's TOML syntax; a syntax error is "SOURCE:LINE: what toml++ says".
  static toml::table parse(const std::string& text, const std::string& source) {
    try {
      return toml::parse(text, source);
    } catch (const toml::parse_error& e) {
      std::ostringstream m;
      m << source << ":" << e.source().begin.line << ": " << e.description();
      throw InputError(m.str());
    }
  }

  [[noreturn]] void fail(const toml::node* node, const std::string& field, const std::string& what) const {
    std::ostringstream m;
    m << source_;
    if (node && node->source().begin.line > 0) m << ":" << node->source().begin.line;
    m << ": " << field << ": " << what;
    throw InputError(m.str());
  }

  /// Every key of `t` must be in `allowed`; `where` is the table's dotted name ("" at the root).
  void only_keys(const toml::table& t, const std::string& where, const std::set<std::string>& allowed) const {
    for (const auto& [key, value] : t)
      if (!allowed.count(std::string(key.str())))
        fail(&value, (where.empty() ? "" : where + ".") + std::string(key.str()), "unknown field");
  }

  const std::string& source() const { return source_; }

  static std::string fmt(double v) {
    std::ostringstream s;
    s << v;
    return s.str();
  }

 private:
  std::string source_;
};

}  // namespace fogcal::bench::detail
