// fogcal upload: write a coefficient file into the probe, commit it, read it back, compare
// (docs/coefficient-file.md §Upload, docs/probe-protocol.md §The coefficient file).
#include "upload_command.hpp"
#include "command.hpp"

#include <chrono>
#include <cstdio>
#include <memory>
#include <optional>

#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/coefficient_transfer.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/probe_link.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/wire/coefficient_image.hpp"

namespace fogcal::cli {

namespace {

struct UploadOptions {
  std::string probe_uri;
  std::string path;
  std::string store_path;
  int timeout_ms = 2000;
};

const char* result_name(wire::probe::Result r) {
  switch (r) {
    case wire::probe::Result::BadCrc: return "BadCrc: the bytes it received differ from the file";
    case wire::probe::Result::BadValue: return "BadValue: it will not run this file";
    case wire::probe::Result::BadLength: return "BadLength";
    case wire::probe::Result::Unsupported: return "Unsupported: it has no coefficient-file commands";
    case wire::probe::Result::Busy: return "Busy";
    case wire::probe::Result::Ok: return "Ok";
  }
  return "an unknown result";
}

int run(const UploadOptions& o) {
  using namespace std::chrono;
  const bench::LoadedCoefficientFile file = bench::load_coefficient_file(o.path);  // verified, or exit 2
  std::unique_ptr<bench::RunStore> store;
  if (!o.store_path.empty()) store = bench::RunStore::open_existing(o.store_path);
  const std::unique_ptr<bench::ProbeLink> link = bench::make_probe_link(o.probe_uri);  // a bad URI: InputError
  const auto timeout = milliseconds(o.timeout_ms);
  const std::uint32_t crc = wire::coeff::file_crc32(file.image_bytes);

  bench::UploadRecord record;
  if (store) {  // the file's run, if it is this store's (same id and probe)
    for (const bench::RunHeader& h : store->runs())
      if (h.id == file.image.run_id && h.probe_serial == file.image.probe_serial) record.run = h.id;
  }
  record.file = o.path;
  record.source_sha256 = bench::to_hex(file.image.source_sha256);
  record.image_sha256 = bench::sha256_hex(file.image_bytes);
  record.image_crc32 = crc;
  record.image_bytes = file.image_bytes.size();
  record.probe_uri = link->describe();
  auto finish = [&](const std::string& result, const std::string& detail) {
    record.result = result;
    record.detail = detail;
    if (store) store->record_upload(record);
  };

  enum class Phase { Identify, Write, Commit, ReadBack, Confirm } phase = Phase::Identify;
  try {
    link->open();
    const wire::probe::Identity id = link->identify(timeout);
    record.probe_serial = id.serial_number;
    if (id.serial_number != file.image.probe_serial) {
      const std::string why = o.path + " is made for probe '" + file.image.probe_serial + "', but the probe at " +
                              link->describe() + " is '" + id.serial_number + "': not uploaded";
      finish("refused", why);
      throw bench::InputError(why);
    }
    phase = Phase::Write;
    bench::stage_coefficient_file(*link, file.image_bytes, timeout);
    phase = Phase::Commit;
    bench::commit_coefficient_file(*link, file.image_bytes, timeout);
    phase = Phase::ReadBack;
    const std::vector<std::uint8_t> back = bench::read_coefficient_file(*link, timeout);
    if (back != file.image_bytes) {
      std::size_t at = 0;
      while (at < back.size() && at < file.image_bytes.size() && back[at] == file.image_bytes[at]) ++at;
      const std::string why = "the probe's stored file reads back different from " + o.path + " (from byte " +
                              std::to_string(at) + "; " + std::to_string(back.size()) + " bytes read, " +
                              std::to_string(file.image_bytes.size()) + " written)";
      finish("failed", why);
      std::fprintf(stderr, "fogcal: %s: %s\n", link->describe().c_str(), why.c_str());
      return 1;
    }
    phase = Phase::Confirm;
    const wire::probe::Identity after = link->identify(timeout);
    if (after.coefficient_file &&
        (!after.coefficient_file->valid || after.coefficient_file->crc32 != crc ||
         after.coefficient_file->length != file.image_bytes.size() ||
         after.coefficient_file->source_sha256 != file.image.source_sha256)) {
      const std::string why = "the probe's Identify does not report the file just stored (valid " +
                              std::string(after.coefficient_file->valid ? "yes" : "no") + ")";
      finish("failed", why);
      std::fprintf(stderr, "fogcal: %s: %s\n", link->describe().c_str(), why.c_str());
      return 1;
    }
  } catch (const bench::ProbeLinkError& e) {
    const bool refused = e.kind() == bench::ProbeLinkError::Kind::Refused;
    std::string why;
    if (phase == Phase::Commit && refused)
      why = "the probe refused the commit (" + std::string(result_name(e.result().value_or(wire::probe::Result::Busy))) +
            "); its stored coefficient file is unchanged";
    else if (phase == Phase::Write && refused)
      why = "the probe refused a chunk (" + std::string(result_name(e.result().value_or(wire::probe::Result::Busy))) +
            "); nothing committed, its stored coefficient file is unchanged";
    else if (phase == Phase::Identify || phase == Phase::Write)
      why = std::string(e.what()) + "; nothing committed, the probe's stored coefficient file is unchanged";
    else if (phase == Phase::Commit)
      why = std::string(e.what()) + "; whether the commit took is unknown: upload again";
    else
      why = std::string(e.what()) + "; the file was committed but not confirmed: upload again";
    finish(refused ? "refused" : "failed", why);
    std::fprintf(stderr, "fogcal: %s: %s\n", o.probe_uri.c_str(), why.c_str());
    return 1;
  }
  char detail[160];
  std::snprintf(detail, sizeof detail, "stored, read back identical (%zu bytes, CRC-32 0x%08x)", file.image_bytes.size(), crc);
  finish("ok", detail);
  std::printf("fogcal upload: probe %s at %s now runs %s (content_sha256 %s): %s\n", record.probe_serial.c_str(),
              link->describe().c_str(), o.path.c_str(), record.source_sha256.c_str(), detail);
  if (store) std::printf("fogcal upload: recorded in %s\n", o.store_path.c_str());
  return 0;
}

}  // namespace

void add_upload_command(CLI::App& app) {
  auto [c, o] = add_command<UploadOptions>(app, "upload", "Write a coefficient file into the probe, commit it, read it back", run);
  c->add_option("--probe", o->probe_uri, "The probe: tcp://HOST:PORT or serial:///dev/DEVICE?baud=115200")->required();
  c->add_option("file", o->path, "FILE.json (the image is generated from it) or FILE.bin")->required();
  add_store_option(c, o->store_path, "Run store to record the upload in (docs/run-store.md)");
  c->add_option("--timeout-ms", o->timeout_ms, "Reply timeout of each command, ms")->check(CLI::Range(10, 60000));
}

}  // namespace fogcal::cli
