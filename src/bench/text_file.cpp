#include "fogcal/bench/text_file.hpp"

#include <fstream>
#include <sstream>

#include "fogcal/bench/input_error.hpp"

namespace fogcal::bench {

std::string read_text_file(const std::string& path, std::string_view what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open " + std::string(what));
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace fogcal::bench
