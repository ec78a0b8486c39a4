// Exception boundary of the bridge: cxx calls rust::behavior::trycatch around every bridge
// function declared `-> Result<T>`. Its default only catches std::exception; OCCT's
// Standard_Failure is not one and would abort the process (FreeCAD with it). This header is
// included first by every bridge header so that cxx picks this overload.
#pragma once
#include <Standard_Failure.hxx>
#include <exception>
#include <string>

namespace rust {
namespace behavior {
template <typename Try, typename Fail>
static void trycatch(Try &&func, Fail &&fail) noexcept try {
  func();
} catch (const Standard_Failure &e) {
  std::string msg = std::string(e.DynamicType()->Name()) + ": " +
                    (e.GetMessageString() ? e.GetMessageString() : "");
  fail(msg.c_str());
} catch (const std::exception &e) {
  fail(e.what());
} catch (...) {
  fail("unknown C++ exception");
}
} // namespace behavior
} // namespace rust
