// Ctrl-C during plies.train and plies.cv. They run with the GIL released, and
// Python's own SIGINT handler only sets a flag that the interpreter checks
// between bytecodes, so a Ctrl-C after 6 s landed when the call returned
// (132 s), after the model file was written: the user believed the run had
// stopped. For the call, SIGINT sets plies' stop flag (src/interrupt.hpp)
// instead; the loops throw Interrupted at their next batch, fold or tree, and
// the call raises KeyboardInterrupt (or what the user's own SIGINT handler
// raises) with no output written. The flag is the process's: a Ctrl-C also
// stops a plies.train or plies.cv running in another Python thread at that
// moment, which then raises KeyboardInterrupt in its thread.
#pragma once

#include <pybind11/pybind11.h>
#include <signal.h>

#include <exception>

#include "src/interrupt.hpp"

namespace plies::python {

class SigintStops {
 public:
  SigintStops() {  // with the GIL held
    // Python runs signal handlers in its main thread only; a call from another
    // thread leaves SIGINT to Python (it interrupts the main thread as usual).
    namespace py = pybind11;
    const py::module_ threading = py::module_::import("threading");
    if (!threading.attr("current_thread")().is(threading.attr("main_thread")())) return;
    // SIGINT ignored (nohup, a background job, signal.signal(SIGINT, SIG_IGN)) stays ignored.
    struct sigaction now {};
    if (::sigaction(SIGINT, nullptr, &now) != 0 || now.sa_handler == SIG_IGN) return;
    stop_requested() = false;
    struct sigaction sa {};
    sa.sa_handler = [](int) { stop_requested() = true; };
    sa.sa_flags = SA_ONSTACK;  // as Python's own handler
    sigemptyset(&sa.sa_mask);
    installed_ = ::sigaction(SIGINT, &sa, &previous_) == 0;
  }
  ~SigintStops() {
    if (!installed_) return;
    ::sigaction(SIGINT, &previous_, nullptr);
    // A Ctrl-C after the last poll (the call finished anyway): Python raises
    // KeyboardInterrupt at its next bytecode, as it would have.
    if (stop_requested() && std::uncaught_exceptions() == 0) PyErr_SetInterrupt();
    stop_requested() = false;
  }
  SigintStops(const SigintStops&) = delete;
  SigintStops& operator=(const SigintStops&) = delete;

 private:
  bool installed_ = false;
  struct sigaction previous_ {};
};

}  // namespace plies::python
