#pragma once
// The query of a link URI (`rtu:///dev/ttyUSB0?baud=115200&parity=N`, `serial:///dev/x?baud=…`):
// KEY=VALUE items separated by '&', shared by the stand's and the probe's URIs.

#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace fogcal::bench {

/// The items of `query` in order. Throws std::invalid_argument naming `uri` for an item that is
/// not KEY=VALUE; empty items ("a=1&&b=2") are skipped.
inline std::vector<std::pair<std::string, std::string>> uri_query_items(const std::string& uri, const std::string& query) {
  std::vector<std::pair<std::string, std::string>> items;
  std::size_t at = 0;
  while (at < query.size()) {
    const std::size_t amp = query.find('&', at);
    const std::string item = query.substr(at, amp == std::string::npos ? std::string::npos : amp - at);
    at = amp == std::string::npos ? query.size() : amp + 1;
    if (item.empty()) continue;
    const std::size_t eq = item.find('=');
    if (eq == std::string::npos || eq == 0) throw std::invalid_argument(uri + ": '" + item + "' is not KEY=VALUE");
    items.emplace_back(item.substr(0, eq), item.substr(eq + 1));
  }
  return items;
}

}  // namespace fogcal::bench
