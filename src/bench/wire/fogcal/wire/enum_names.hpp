#pragma once
// An enumeration's names written once, as a table, for both directions: the name a value is
// printed and written with, and the value a name (in any case) is read as.

#include <cstddef>
#include <optional>
#include <string_view>

namespace fogcal::wire {

template <class E>
struct EnumName {
  E value;
  const char* name;
};

/// The name of `value` in `names`; "?" for a value not in the table.
template <class E, std::size_t N>
const char* name_of(E value, const EnumName<E> (&names)[N]) {
  for (const EnumName<E>& n : names)
    if (n.value == value) return n.name;
  return "?";
}

/// The value whose name is `text`, ignoring ASCII case; nullopt for any other text.
template <class E, std::size_t N>
std::optional<E> value_named(std::string_view text, const EnumName<E> (&names)[N]) {
  auto lower = [](char c) { return c >= 'A' && c <= 'Z' ? static_cast<char>(c - 'A' + 'a') : c; };
  for (const EnumName<E>& n : names) {
    const std::string_view name = n.name;
    if (name.size() != text.size()) continue;
    bool same = true;
    for (std::size_t i = 0; i < name.size() && same; ++i) same = lower(name[i]) == lower(text[i]);
    if (same) return n.value;
  }
  return std::nullopt;
}

}  // namespace fogcal::wire
