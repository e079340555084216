/// \file dicom_isolated.cpp
/// DICOM reading in a child process (dicom.h: load_dicom_isolated, list_dicom_series_isolated). GDCM, as Debian
/// builds it, keeps its assert()s: a crafted file can abort the process that parses it, and element lengths are
/// trusted before they are read. The series logic refuses the lying lengths it can see (check_element_lengths),
/// but GDCM's fallbacks for files it cannot parse are not all foreseeable, so a server parses DICOM in a forked
/// child: whatever GDCM does to it, the parent gets a volume or a VolumeError, and every other session goes on.
/// The child sends its answer through a pipe in a small private format; a child that dies, or outlives its
/// deadline, is an error.

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <chrono>
#include <cstring>
#include <string>
#include <vector>

#include "iso/dicom.h"

namespace iso {
namespace {

/// Appends plain values and length-prefixed strings; the reader takes them back in the same order.
struct Writer {
  std::string out;
  template <typename T>
  void put(const T& v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  void put_string(const std::string& s) {
    put<std::uint64_t>(s.size());
    out += s;
  }
};

struct Reader {
  const std::string& in;
  std::size_t at = 0;
  template <typename T>
  T get() {
    if (in.size() - at < sizeof(T)) throw VolumeError("the DICOM reader's answer is cut short");
    T v;
    std::memcpy(&v, in.data() + at, sizeof v);
    at += sizeof v;
    return v;
  }
  std::string get_string() {
    const auto n = get<std::uint64_t>();
    if (in.size() - at < n) throw VolumeError("the DICOM reader's answer is cut short");
    std::string s = in.substr(at, n);
    at += n;
    return s;
  }
};

void write_all(int fd, const std::string& bytes) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;  // the parent gave up on us
    done += static_cast<std::size_t>(n);
  }
}

/// The child's process and the read end of its pipe: on every way out of run_in_child (an exception included)
/// the child is killed if it still runs, reaped, and the descriptor closed.
struct ChildGuard {
  pid_t pid = -1;
  int fd = -1;
  bool reaped = false;
  int status = 0;
  int wait() {
    while (!reaped && ::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    reaped = true;
    return status;
  }
  ~ChildGuard() {
    if (fd >= 0) ::close(fd);
    if (pid > 0 && !reaped) {
      ::kill(pid, SIGKILL);
      wait();
    }
  }
};

/// The child's side: no descriptor of the parent's but the pipe (a listening port must close with the
/// parent), dies with the parent, is the first the OOM killer takes, and crashes by its signal.
void enter_child(int keep_fd, pid_t parent) {
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) ::_exit(1);  // the parent died before the line above
  if (FILE* f = std::fopen("/proc/self/oom_score_adj", "w")) {
    std::fputs("1000", f);
    std::fclose(f);
  }
  // Crashes end the child by their signal, whatever handlers the parent installed (a fuzzer's, a debugger's):
  // the parent reads the signal and answers with an error.
  for (int sig : {SIGABRT, SIGSEGV, SIGBUS, SIGFPE, SIGILL}) ::signal(sig, SIG_DFL);
  const bool closed = (keep_fd <= 3 || ::close_range(3, static_cast<unsigned>(keep_fd) - 1, 0) == 0) &&
                      ::close_range(static_cast<unsigned>(keep_fd) + 1, ~0U, 0) == 0;
  if (!closed)  // close_range unavailable (kernels before 5.9): one by one
    for (int fd = 3; fd < 65536; ++fd)
      if (fd != keep_fd) ::close(fd);
}

/// Runs `work` (which fills a Writer, or throws VolumeError) in a child; returns what it wrote, its first byte
/// the kind ('V'). `what` names the source in errors; an answer longer than `max_answer` is refused.
std::string run_in_child(const std::string& what, double timeout_s, std::uint64_t max_answer,
                         const std::function<void(Writer&)>& work) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0)
    throw VolumeError(what + ": cannot start the DICOM reader (pipe: " + std::strerror(errno) + ")");
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    throw VolumeError(what + ": cannot start the DICOM reader (fork: " + std::strerror(errno) + ")");
  }
  if (pid == 0) {
    // The child: one thread (the caller's), a copy of the parent's memory. It must not return into the caller.
    ::close(fds[0]);
    enter_child(fds[1], parent);
    Writer w;
    w.out.push_back('V');
    try {
      work(w);
    } catch (const std::exception& e) {
      w.out.assign(1, 'E');
      w.put_string(e.what());
    }
    write_all(fds[1], w.out);
    ::_exit(0);
  }
  ::close(fds[1]);
  ChildGuard child{pid, fds[0]};
  std::string answer;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  bool timed_out = false, too_long = false;
  char buf[1 << 16];
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{child.fd, POLLIN, 0};
    const int ready = ::poll(&p, 1, static_cast<int>(std::min<long long>(left.count(), 1000)));
    if (ready <= 0) continue;  // EINTR or nothing yet
    const ssize_t n = ::read(child.fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    if (answer.size() + static_cast<std::size_t>(n) > max_answer) {
      too_long = true;
      break;
    }
    answer.append(buf, static_cast<std::size_t>(n));
  }
  if (timed_out || too_long) ::kill(pid, SIGKILL);
  const int status = child.wait();
  if (timed_out)
    throw VolumeError(what + ": reading the DICOM source took longer than " + std::to_string(int(timeout_s)) + " s");
  if (too_long) throw VolumeError(what + ": the DICOM reader's answer is larger than the volume may be");
  if (WIFSIGNALED(status))
    throw VolumeError(what + ": the DICOM reader failed on this input (GDCM stopped with signal " +
                      std::to_string(WTERMSIG(status)) + "): a damaged or hostile file");
  // A child that exits on its own with a failure status did not get to answer: a sanitizer report (the fuzzer
  // treats this one as a finding), or memory exhausted.
  if (WIFEXITED(status) && WEXITSTATUS(status) != 0)
    throw VolumeError(what + ": the DICOM reader exited with status " + std::to_string(WEXITSTATUS(status)));
  if (answer.empty()) throw VolumeError(what + ": the DICOM reader ended without an answer");
  if (answer[0] == 'E') {
    Reader r{answer, 1};
    throw VolumeError(r.get_string());
  }
  return answer;
}

}  // namespace

Volume load_dicom_isolated(const std::string& path, const LoadOptions& opts, double timeout_s) {
  const std::uint64_t max_answer = opts.max_bytes.value_or(kMaxLoadBytes) + (std::uint64_t{1} << 20);
  const std::string bytes = run_in_child(path, timeout_s, max_answer, [&](Writer& w) {
    const Volume v = load_dicom(path, opts);
    for (int d : v.dims) w.put<std::int32_t>(d);
    for (double s : v.spacing) w.put(s);
    w.put<std::uint8_t>(v.orientation.has_value());
    const PatientOrientation o = v.orientation.value_or(PatientOrientation{});
    for (const auto& axis : o.axes)
      for (double x : axis) w.put(x);
    for (double x : o.origin) w.put(x);
    for (const std::string* s : {&v.source, &v.unit, &v.modality, &v.description}) w.put_string(*s);
    w.put<std::uint64_t>(v.warnings.size());
    for (const auto& warning : v.warnings) w.put_string(warning);
    w.put<std::uint64_t>(v.samples.size());
    w.out.append(reinterpret_cast<const char*>(v.samples.data()), v.samples.size() * sizeof(float));
  });
  Reader r{bytes, 1};
  Volume v;
  for (int& d : v.dims) d = r.get<std::int32_t>();
  for (double& s : v.spacing) s = r.get<double>();
  const bool oriented = r.get<std::uint8_t>() != 0;
  PatientOrientation o;
  for (auto& axis : o.axes)
    for (double& x : axis) x = r.get<double>();
  for (double& x : o.origin) x = r.get<double>();
  if (oriented) v.orientation = o;
  for (std::string* s : {&v.source, &v.unit, &v.modality, &v.description}) *s = r.get_string();
  const auto warnings = r.get<std::uint64_t>();
  for (std::uint64_t i = 0; i < warnings && i < 1000; ++i) v.warnings.push_back(r.get_string());
  const auto count = r.get<std::uint64_t>();
  check_dims(v.dims, path);
  if (count != v.voxel_count() || bytes.size() - r.at != count * sizeof(float))
    throw VolumeError(path + ": the DICOM reader's answer does not match its dimensions");
  v.samples.resize(count);
  std::memcpy(v.samples.data(), bytes.data() + r.at, count * sizeof(float));
  return v;
}

std::vector<DicomSeriesInfo> list_dicom_series_isolated(const std::string& path, double timeout_s) {
  const std::string bytes = run_in_child(path, timeout_s, std::uint64_t{64} << 20, [&](Writer& w) {
    const auto list = list_dicom_series(path);
    w.put<std::uint64_t>(list.size());
    for (const auto& s : list) {
      for (const std::string* t : {&s.uid, &s.modality, &s.description, &s.problem}) w.put_string(*t);
      for (int n : {s.number, s.images, s.usable, s.left_out, s.size[0], s.size[1]}) w.put<std::int32_t>(n);
    }
  });
  Reader r{bytes, 1};
  std::vector<DicomSeriesInfo> out(static_cast<std::size_t>(std::min<std::uint64_t>(r.get<std::uint64_t>(), 100000)));
  for (auto& s : out) {
    for (std::string* t : {&s.uid, &s.modality, &s.description, &s.problem}) *t = r.get_string();
    for (int* n : {&s.number, &s.images, &s.usable, &s.left_out, &s.size[0], &s.size[1]}) *n = r.get<std::int32_t>();
  }
  return out;
}

}  // namespace iso
