// A run put together: checks, the store's lock, resume, connection (docs/sequencer.md).
#include "fogcal/bench/run_session.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <vector>

#include "fogcal/bench/link_uri.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/probe_frame.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/bench/text_file.hpp"

namespace fogcal::bench {

namespace {

std::string run_name(std::int64_t id) { return "run " + std::to_string(id); }

std::string number(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

/// The stand's link a run was started with: RunHeader::turntable is ModbusTurntable::describe(),
/// "modbus URI unit N", and " map 'NAME'" on a described map (docs/run-store.md). Empty if the
/// text is not of that form.
std::string stored_stand_link(const RunHeader& h) {
  const std::string prefix = "modbus ";
  const std::size_t unit = h.turntable.find(" unit ");  // the first: a map's name may hold one
  if (h.turntable.rfind(prefix, 0) != 0 || unit == std::string::npos || unit < prefix.size()) return {};
  return h.turntable.substr(prefix.size(), unit - prefix.size());
}

/// Whether a console operator reading `fd` could answer a question: the descriptor is open and
/// is not /dev/null, an empty file or a pipe whose writer has gone.
bool console_can_answer(int fd) {
  struct stat st{};
  if (fd < 0 || ::fstat(fd, &st) != 0) return false;
  if (S_ISCHR(st.st_mode) && st.st_rdev == makedev(1, 3)) return false;  // /dev/null
  if (S_ISREG(st.st_mode)) return st.st_size > 0;
  if (S_ISFIFO(st.st_mode)) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 0) == 1 && (p.revents & POLLHUP) && !(p.revents & POLLIN)) return false;
  }
  return true;
}

bool is_link_uri(const std::string& text, LinkRole role) {
  try {
    parse_link_uri(text, role);
    return true;
  } catch (const InputError&) {
    return false;
  }
}

/// A link URI given as `option`, checked (none given: nothing to check).
void check_option_uri(const std::string& option, const std::string& uri, LinkRole role) {
  if (uri.empty()) return;
  try {
    parse_link_uri(uri, role);
  } catch (const InputError& e) {
    throw InputError(option + ": " + e.what());
  }
}

/// The run to resume in `store`: `requested`, or the latest one not complete.
RunHeader run_to_resume(const RunStore& store, std::optional<std::int64_t> requested) {
  std::optional<RunHeader> run;
  if (requested) {
    run = store.run(*requested);  // StoreError "FILE: no run N"
  } else {
    for (const RunHeader& h : store.runs())
      if (h.status != RunStatus::Complete) run = h;
    if (!run) throw InputError(store.path() + ": no unfinished run to resume");
  }
  if (run->status == RunStatus::Complete)
    throw InputError(store.path() + ": " + run_name(run->id) + " is already complete");
  return *run;
}

/// The checks a resumed run and the bench file must pass before anything connects.
void check_resumable(const PreparedRun& p, const std::string& store_path) {
  const RunHeader& h = *p.resumed;
  const std::string run = store_path + ": " + run_name(h.id);
  if (!p.request.plan_path.empty() && sha256_hex(read_text_file(p.request.plan_path, "plan file")) != h.plan_hash)
    throw InputError(p.request.plan_path + ": differs from the plan " + run_name(h.id) + " was started with (" +
                     h.plan_name + "); resume without --plan or with the same file");
  if (h.stand_axes != p.bench.turntable.axes)
    throw InputError(run + " was on a " + std::to_string(h.stand_axes) + "-axis stand, " + p.request.bench_path +
                     " describes a " + std::to_string(p.bench.turntable.axes) + "-axis one");
  if (std::abs(h.site.latitude - p.bench.site.latitude) > 1e-9 || std::abs(h.site.height - p.bench.site.height) > 1e-3 ||
      h.site.gravity() != p.bench.site.gravity())
    throw InputError(run + " was at another site than " + p.request.bench_path +
                     " describes (latitude, height or gravity differ)");
  if (!h.probe_type.same_as(p.bench.probe.type))
    throw InputError(run + " was of another probe type than " + p.request.bench_path +
                     " describes ([probe.type]: the nominal scales, the channels' mapping or the temperature scale differ)");
}

}  // namespace

// ---------------------------------------------------------------- the lock

RunLock::RunLock(const std::string& store_path) : path_(store_path + ".lock") {
  fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw StoreError(path_ + ": cannot create the lock file: " + std::strerror(errno));
  struct flock l{};
  l.l_type = F_WRLCK;
  l.l_whence = SEEK_SET;
  if (::fcntl(fd_, F_OFD_SETLK, &l) != 0) {
    ::close(fd_);
    fd_ = -1;
    throw StoreError(store_path + ": in use by another fogcal run (lock " + path_ + ")");
  }
  set_run(0);
}

RunLock::~RunLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the lock
}

void RunLock::set_run(std::int64_t run) {
  const std::string text = std::to_string(run) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, text.data(), text.size(), 0) != static_cast<ssize_t>(text.size()))
    throw StoreError(path_ + ": cannot write the lock file: " + std::strerror(errno));
}

std::optional<std::int64_t> RunLock::holder(const std::string& store_path) {
  const std::string path = store_path + ".lock";
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return std::nullopt;  // never run, or removed: nobody holds it
  struct flock l{};
  l.l_type = F_RDLCK;  // would a reader be refused? Then a writer holds it
  l.l_whence = SEEK_SET;
  const bool held = ::fcntl(fd, F_OFD_GETLK, &l) == 0 && l.l_type != F_UNLCK;
  std::optional<std::int64_t> run;
  if (held) {
    char buf[32] = {};
    const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
    run = n > 0 ? std::strtoll(buf, nullptr, 10) : 0;
  }
  ::close(fd);
  return run;
}

bool is_interrupted(const RunHeader& run, std::optional<std::int64_t> lock_holder) {
  return run.status == RunStatus::Running && lock_holder != run.id;
}

std::string shown_status(const RunHeader& run, std::optional<std::int64_t> lock_holder) {
  return is_interrupted(run, lock_holder) ? "interrupted" : to_string(run.status);
}

// ---------------------------------------------------------------- the checks

PreparedRun prepare_run(const RunRequest& r, int console_fd) {
  PreparedRun p;
  p.request = r;
  if (r.run && !r.resume) throw InputError("--run " + std::to_string(*r.run) + " needs --resume (a new run gets the next id)");
  if (r.operator_kind != "console" && r.operator_kind != "auto")
    throw InputError("--operator: must be console or auto, got '" + r.operator_kind + "'");
  check_option_uri("--turntable", r.turntable_uri, LinkRole::Stand);
  check_option_uri("--probe", r.probe_uri, LinkRole::Probe);
  check_option_uri("--chamber", r.chamber_uri, LinkRole::Chamber);
  check_option_uri("--sim-control", r.sim_control, LinkRole::SimControl);
  p.bench = load_bench(r.bench_path);
  p.bench_text = self_contained_bench_text(r.bench_path);  // with a map file it names inline

  namespace fs = std::filesystem;
  std::error_code ec;
  const bool store_exists = fs::exists(r.store_path, ec);
  if (store_exists) {
    // A file that is not a fogcal run store (or of a newer schema) is refused before anything.
    const std::unique_ptr<RunStore> store = RunStore::open_existing(r.store_path);
    if (r.resume) {
      p.resumed = run_to_resume(*store, r.run);
      p.plan_text = p.resumed->plan_text;
      p.plan = parse_plan(p.plan_text, r.store_path + " (plan of " + run_name(p.resumed->id) + ")");
    }
  } else if (r.resume) {
    throw InputError(r.store_path + ": no such run store: nothing to resume");
  } else {
    const fs::path dir = fs::absolute(r.store_path, ec).parent_path();
    if (!fs::is_directory(dir, ec) || ::access(dir.c_str(), W_OK) != 0)
      throw InputError(r.store_path + ": cannot create the run store: " + dir.string() +
                       " is not a writable directory");
  }
  if (!r.resume) {
    if (r.plan_path.empty()) throw InputError("fogcal run: --plan FILE is required (or --resume)");
    p.plan_text = read_text_file(r.plan_path, "plan file");
    p.plan = parse_plan(p.plan_text, r.plan_path);
  }
  if (std::abs(p.plan.sample_rate - p.bench.probe.sample_rate_hz) > 1e-9)
    throw InputError(p.plan.source + ": sample_rate_hz " + number(p.plan.sample_rate) + " but " + r.bench_path +
                     " sets the probe to " + number(p.bench.probe.sample_rate_hz) + " Hz");

  // The links: given on the command line, else those the resumed run was started with, else the
  // bench file's.
  p.links_from = r.bench_path;
  if (p.resumed) {
    check_resumable(p, r.store_path);
    // (A stored link that is not a URI, from another driver, is not reused.)
    const std::string stand = stored_stand_link(*p.resumed), probe = p.resumed->probe_link;
    if (is_link_uri(stand, LinkRole::Stand)) p.bench.turntable.uri = stand;
    if (is_link_uri(probe, LinkRole::Probe)) p.bench.probe.uri = probe;
    if (is_link_uri(stand, LinkRole::Stand) || is_link_uri(probe, LinkRole::Probe)) p.links_from = run_name(p.resumed->id) + "'s";
  }
  // A plan with temperature set points needs the bench's chamber, and each set point within its
  // limits (docs/plan-format.md §Temperatures): refused here, before anything is written.
  if (!p.plan.temperatures.empty()) {
    if (!p.bench.chamber)
      throw InputError(p.plan.source + ": the plan has temperature set points but " + r.bench_path +
                       " has no [chamber] (docs/bench-file.md)");
    for (const calib::TemperatureStage& st : p.plan.temperatures)
      if (st.set_point_degc < p.bench.chamber->min_set_point_degc || st.set_point_degc > p.bench.chamber->max_set_point_degc)
        throw InputError(p.plan.source + ": set point " + number(st.set_point_degc) + " degC is outside " + r.bench_path +
                         "'s chamber limits " + number(p.bench.chamber->min_set_point_degc) + " ... " +
                         number(p.bench.chamber->max_set_point_degc) + " degC (chamber.min_set_point_degc, "
                         "chamber.max_set_point_degc)");
    if (!r.chamber_uri.empty()) p.bench.chamber->uri = r.chamber_uri;
  }
  if (!r.turntable_uri.empty()) p.bench.turntable.uri = r.turntable_uri;
  if (!r.probe_uri.empty()) p.bench.probe.uri = r.probe_uri;
  if (!r.turntable_uri.empty() || !r.probe_uri.empty()) p.links_from = "the command line's";

  // The operator: what it needs is there before anything moves.
  const bool flips = p.bench.turntable.axes == 1;
  if (r.operator_kind == "auto" && flips && r.sim_control.empty())
    throw InputError("--operator auto on a single-axis table (" + r.bench_path +
                     ") flips the fixture through fogcal-sim's control port: give --sim-control HOST:PORT");
  if (r.operator_kind == "console" && flips && !console_can_answer(console_fd))
    throw InputError("--operator console on a single-axis table (" + r.bench_path +
                     ") asks for each flip on standard input, which is closed or at its end; run from a terminal "
                     "(or --operator auto with fogcal-sim)");
  return p;
}

// ---------------------------------------------------------------- the session

RunSession::RunSession(PreparedRun prepared, LogSink log)
    : p_(std::move(prepared)), log_(std::move(log)), lock_(p_.request.store_path) {
  if (!p_.resumed) return;
  // Checked again under the lock: another fogcal run may have finished it meanwhile.
  store_ = RunStore::open_existing(p_.request.store_path);
  const RunHeader now = run_to_resume(*store_, p_.resumed->id);
  run_ = now.id;
  lock_.set_run(run_);
}

RunSession::~RunSession() = default;

void RunSession::record(const std::string& line, bool warning) {
  if (log_) log_(line, warning);
  if (store_ && run_ > 0) store_->log_event(run_, line);
}

void RunSession::unreachable(const char* what, const std::string& uri, const std::string& why) {
  const std::string line = std::string("cannot reach the ") + what + " at " + uri + " (" + p_.links_from +
                           " link): " + why + "; is it on and the link right? fogcal-sim chooses its ports when it " +
                           "starts and prints them: give them with --turntable and --probe";
  record(line, true);
  throw BenchUnreachable(line);
}

void RunSession::connect(Turntable& stand, ProbeLink& probe) {
  try {
    connect_and_begin(stand, probe);
  } catch (const InputError& e) {  // only the devices could tell: the log says it too
    record(e.what(), true);
    throw;
  }
}

void RunSession::connect_and_begin(Turntable& stand, ProbeLink& probe) {
  const std::string& stand_uri = p_.bench.turntable.uri;
  const std::string& probe_uri = p_.bench.probe.uri;
  record((p_.resumed ? "resuming " + run_name(run_) : std::string("a new run")) + " in " + p_.request.store_path +
         ": connecting to the stand at " + stand_uri + " and the probe at " + probe_uri + " (" + p_.links_from +
         " links)");
  try {
    stand.connect();
  } catch (const TurntableError& e) {
    if (e.kind() == TurntableError::Kind::Protocol) throw InputError(p_.request.bench_path + ": " + e.what());
    if (e.kind() != TurntableError::Kind::NotHomed) unreachable("stand", stand_uri, e.what());
    // Not homed: the sequencer homes it.
  }
  wire::probe::Identity identity;
  try {
    probe.open();
    identity = probe.identify(p_.bench.probe.command_timeout);
  } catch (const ProbeLinkError& e) {
    unreachable("probe", probe_uri, e.what());
  }
  // The probe's own word on its type (Identify, protocol 1.2) against the bench file's
  // (docs/probe-protocol.md §Identity): a disagreement is refused before anything is acquired.
  if (identity.probe_type && identity.probe_type->known) {
    if (const auto why = type_disagreement(p_.bench.probe.type, *identity.probe_type))
      throw InputError(p_.request.bench_path + ": probe " + identity.serial_number + " on " + probe.describe() +
                       " is not of the type [probe.type] declares: " + *why);
    record("probe " + identity.serial_number + " reports its type (protocol 1." + std::to_string(identity.protocol_minor) +
           "): its channels' scales, mapping and temperature scale agree with [probe.type]");
  } else {
    record("probe " + identity.serial_number + " reports no type (protocol 1." + std::to_string(identity.protocol_minor) +
           (identity.probe_type ? ", type not known" : "") +
           "): [probe.type]'s scales, channel mapping and temperature scale are taken as declared, unchecked; a wrong "
           "sign or axis, or a gyro scale off by more than the turn tolerance, holds the run at its first turn");
  }
  if (p_.request.check) p_.request.check(p_.bench, p_.plan, identity, stand);
  if (p_.resumed) {
    const RunHeader h = store_->run(run_);
    if (h.probe_serial != identity.serial_number)
      throw InputError(p_.request.store_path + ": " + run_name(run_) + " was of probe " + h.probe_serial +
                       ", the probe on " + probe.describe() + " is " + identity.serial_number);
    store_->set_status(run_, RunStatus::Running);
  } else {
    store_ = RunStore::open(p_.request.store_path);
    RunHeader h;
    h.software_version = FOGCAL_VERSION;
    h.probe_serial = identity.serial_number;
    h.probe_firmware = identity.firmware;
    h.plan_name = p_.plan.name;
    h.plan_text = p_.plan_text;
    h.plan_hash = sha256_hex(p_.plan_text);
    h.bench_text = p_.bench_text;
    h.turntable = stand.describe();
    h.probe_link = probe.describe();
    h.site = p_.bench.site;
    h.probe_type = p_.bench.probe.type;  // [probe.type]: what the stored frames are mapped with, the solvers and the Allan input convert with
    h.sample_rate = p_.plan.sample_rate;
    h.step_count = p_.plan.steps.size();
    h.stand_axes = stand.axis_count();
    run_ = store_->begin_run(h);
    lock_.set_run(run_);
  }
  record(run_name(run_) + " in " + p_.request.store_path + ": plan '" + p_.plan.name + "' (" +
         std::to_string(p_.plan.steps.size()) + " steps), probe " + identity.serial_number + " (" + probe.describe() +
         "), stand " + stand.describe());
}

std::string RunSession::resume_command() const {
  return "fogcal " + p_.request.command + " --bench " + p_.request.bench_path + " --store " + p_.request.store_path +
         (p_.request.command_options.empty() ? "" : " " + p_.request.command_options) + " --resume --run " + std::to_string(run_);
}

std::string RunSession::closing_line(RunState end) const {
  if (end != RunState::Complete)
    return run_name(run_) + (end == RunState::Aborted ? " aborted" : " held") + "; resume with: " + resume_command();
  bool points = false;
  std::vector<std::string> records;
  for (const calib::PlanStep& s : p_.plan.steps) {
    if (const auto* r = std::get_if<calib::RecordStep>(&s)) records.push_back(r->label);
    else if (!std::holds_alternative<calib::StationStep>(s)) points = true;  // stations: fogcal verify goes on
  }
  const std::string store = p_.request.store_path, id = std::to_string(run_);
  std::string line = run_name(run_) + " complete";
  if (points || !records.empty()) line += "; ";
  if (points) line += "solve with: fogcal solve --store " + store + " --run " + id;
  if (points && !records.empty()) line += "; ";
  if (!records.empty()) {
    line += "analyse the noise record with: fogcal allan " + store + " --run " + id + " --record " + records.front();
    if (records.size() > 1) {
      line += " (the run's records:";
      for (const std::string& r : records) line += " " + r;
      line += ")";
    }
  }
  return line;
}

std::string RunSession::stopped(const std::string& why) {
  const std::string line = run_name(run_) + " stopped: " + why;
  if (log_) log_(line, true);
  try {
    if (store_ && run_ > 0) {
      store_->set_status(run_, RunStatus::Held);
      store_->log_event(run_, line);
    }
  } catch (const std::exception& also) {
    if (log_) log_(std::string("and the run's status could not be recorded: ") + also.what(), true);
  }
  return closing_line(RunState::Held);
}

}  // namespace fogcal::bench
