#include "src/progress.hpp"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>

namespace plies {

bool Progress::enabled() { return ::isatty(2) && std::getenv("PLIES_NO_PROGRESS") == nullptr; }

Progress::Progress(std::string label, std::size_t total, std::string unit)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total),
      start_(std::chrono::steady_clock::now()), last_draw_(start_), enabled_(enabled()) {}

Progress::~Progress() { finish(); }

void Progress::advance(std::size_t n) {
  done_ += n;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  std::unique_lock lock(mu_, std::try_to_lock);
  if (!lock.owns_lock() || now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  draw(false);
}

void Progress::set_suffix(std::string s) {
  std::lock_guard lock(mu_);
  suffix_ = std::move(s);
}

void Progress::finish() {
  std::lock_guard lock(mu_);
  if (finished_ || !enabled_) return;
  finished_ = true;
  draw(true);
  std::fputc('\n', stderr);
}

void Progress::draw(bool final) {
  const std::size_t done = done_.load();
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = secs > 0 ? double(done) / secs : 0.0;
  const double frac = total_ ? std::min(1.0, double(done) / double(total_)) : 1.0;
  constexpr int kWidth = 30;
  char bar[kWidth + 1];
  const int filled = int(frac * kWidth);
  for (int i = 0; i < kWidth; ++i) bar[i] = i < filled ? '=' : (i == filled ? '>' : ' ');
  bar[kWidth] = 0;
  const double eta = rate > 0 && done < total_ ? double(total_ - done) / rate : 0.0;
  std::fprintf(stderr, "\r%s [%s] %zu/%zu %.1f%s/s %s %.0fs %s\033[K", label_.c_str(), bar, done, total_, rate,
               unit_.c_str(), final ? "in" : "ETA", final ? secs : eta, suffix_.c_str());
  std::fflush(stderr);
}

}  // namespace plies
