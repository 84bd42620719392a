// fogcal export: the coefficient file (JSON master, and optionally the firmware image) of a
// complete run's saved full-fit solution (docs/coefficient-file.md).
#include "export_command.hpp"
#include "command.hpp"

#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>

#include "fogcal/bench/atomic_file.hpp"
#include "fogcal/bench/calibration_temperatures.hpp"
#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/wire/coefficient_image.hpp"
#include "run_selection.hpp"

namespace fogcal::cli {

namespace {

struct ExportOptions {
  std::string store_path;
  std::optional<std::int64_t> run;
  std::string out_path;
  std::string image_path;
  bool accept_flagged = false;
};

int run(const ExportOptions& o) {
  if (!o.image_path.empty() && std::filesystem::absolute(o.image_path) == std::filesystem::absolute(o.out_path))
    throw bench::InputError(o.out_path + ": --out and --image name the same file");
  bench::check_output_file(o.out_path);  // both before anything is written
  if (!o.image_path.empty()) bench::check_output_file(o.image_path);
  const auto store = bench::RunStore::open_existing(o.store_path);
  const std::int64_t id = select_run(*store, o.run);
  bench::CoefficientFileSources src;
  src.run = store->run(id);
  const std::string missing = missing_steps(*store, id);
  if (!missing.empty())
    throw bench::StoreError(o.store_path + ": run " + std::to_string(id) + " is incomplete: steps " + missing + " of " +
                            std::to_string(src.run.step_count) + " not completed; nothing exported");
  // The file is made from what `fogcal solve` computed and showed the operator, never from a fit
  // made here behind their back: the weighting and the flags are the ones they saw.
  auto solution = store->latest_solution(id);
  if (!solution)
    throw bench::StoreError(o.store_path + ": run " + std::to_string(id) + " has no saved solution; run `fogcal solve --store " +
                            o.store_path + " --run " + std::to_string(id) + "` first");
  src.solution = std::move(*solution);
  src.temperatures = bench::calibration_temperatures(*store, id);
  src.accept_flagged = o.accept_flagged;
  bench::CoefficientFile file;
  try {
    file = bench::make_coefficient_file(src);
  } catch (const bench::InputError& e) {
    throw bench::InputError(o.store_path + ": " + e.what());
  }
  const std::string text = bench::coefficient_file_json(file);
  const std::vector<std::uint8_t> image = bench::encode_image(file);
  bench::write_file_atomically(o.out_path, text);
  std::printf("fogcal export: run %lld (probe %s, plan %s), solution %lld -> %s (content_sha256 %s)\n",
              static_cast<long long>(id), file.probe_serial.c_str(), file.plan_name.c_str(),
              static_cast<long long>(file.solution_id), o.out_path.c_str(), file.content_sha256.c_str());
  if (!o.image_path.empty()) {
    bench::write_file_atomically(o.image_path, image);
    std::printf("fogcal export: firmware image %s: format %u.%u, %zu bytes, file CRC-32 0x%08x, SHA-256 %s\n",
                o.image_path.c_str(), unsigned{wire::coeff::kMajor}, file.correction.temperature ? unsigned{wire::coeff::kMinor} : 0u, image.size(),
                wire::coeff::file_crc32(image), bench::sha256_hex(image).c_str());
  }
  if (file.flagged_accepted)
    std::printf("fogcal export: %zu flagged observation%s accepted (--accept-flagged); listed in the file\n",
                file.flagged.size(), file.flagged.size() == 1 ? "" : "s");
  return 0;
}

}  // namespace

void add_export_command(CLI::App& app) {
  auto [c, o] = add_command<ExportOptions>(
      app, "export", "Write the coefficient file (JSON, and the firmware image) of a run's saved full fit", run);
  add_store_option(c, o->store_path)->required();
  add_run_option(c, o->run);
  c->add_option("--out", o->out_path, "The JSON coefficient file to write (docs/coefficient-file.md)")->required();
  c->add_option("--image", o->image_path, "Also write the firmware image generated from it");
  c->add_flag("--accept-flagged", o->accept_flagged,
              "Export although the fit flagged observations beyond 4 sigma (they are listed in the file)");
}

}  // namespace fogcal::cli
