// Reading and writing STEP, IGES and BREP; shape statistics and validity checks.
#include "common.h"

#include <BRepCheck.hxx>
#include <BRepCheck_Analyzer.hxx>
#include <BRepCheck_ListOfStatus.hxx>
#include <BRepCheck_Result.hxx>
#include <BRepTools.hxx>
#include <BRepBuilderAPI_NurbsConvert.hxx>
#include <BRep_Builder.hxx>
#include <BRep_Tool.hxx>
#include <IFSelect_ReturnStatus.hxx>
#include <IGESControl_Reader.hxx>
#include <IGESControl_Writer.hxx>
#include <Interface_Static.hxx>
#include <OSD.hxx>
#include <Standard_ErrorHandler.hxx>
#include <Message.hxx>
#include <Message_Messenger.hxx>
#include <Message_Printer.hxx>
#include <STEPControl_Reader.hxx>
#include <STEPControl_Writer.hxx>
#include <TopExp.hxx>
#include <TopExp_Explorer.hxx>
#include <TopTools_IndexedDataMapOfShapeListOfShape.hxx>
#include <TopTools_ListIteratorOfListOfShape.hxx>
#include <TopoDS.hxx>
#include <TopoDS_Vertex.hxx>
#include <TopoDS_Edge.hxx>
#include <TopoDS_Iterator.hxx>

#include <fstream>
#include <mutex>
#include <sstream>
#include <sys/stat.h>

namespace asbuilt {
namespace {

// Interface_Static settings are process-global and shared with FreeCAD: change them only
// under this lock and put them back afterwards.
std::mutex static_settings_lock;

class ScopedStaticSetting {
 public:
  ScopedStaticSetting(const char *name, const char *value) : name_(name) {
    const char *old = Interface_Static::CVal(name);
    had_ = old != nullptr;
    if (had_) old_ = old;
    Interface_Static::SetCVal(name, value);
  }
  ~ScopedStaticSetting() {
    if (had_) Interface_Static::SetCVal(name_, old_.c_str());
  }

 private:
  const char *name_;
  std::string old_;
  bool had_ = false;
};

std::string status_name(IFSelect_ReturnStatus s) {
  switch (s) {
    case IFSelect_RetVoid: return "nothing done";
    case IFSelect_RetDone: return "done";
    case IFSelect_RetError: return "error in the data";
    case IFSelect_RetFail: return "read failed";
    case IFSelect_RetStop: return "stopped";
  }
  return "unknown status";
}

void require_readable_file(const std::string &path, const char *format) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0) fail(std::string(format) + ": " + path + ": no such file");
  if (S_ISDIR(st.st_mode)) fail(std::string(format) + ": " + path + ": is a directory, not a file");
  if (st.st_size == 0) fail(std::string(format) + ": " + path + ": file is empty");
  std::ifstream probe(path, std::ios::binary);
  if (!probe) fail(std::string(format) + ": " + path + ": cannot open for reading");
}

std::unique_ptr<Shape> non_null(const TopoDS_Shape &s, const std::string &what) {
  if (s.IsNull()) fail(what + ": no shape could be read (OCCT returned a null shape)");
  return std::make_unique<Shape>(s);
}

}  // namespace

void catch_occt_signals() {
  static std::once_flag once;
  std::call_once(once, [] { OSD::SetSignal(Standard_False); });
}

void set_occt_console(bool verbose) {
  const Handle(Message_Messenger) &m = Message::DefaultMessenger();
  for (Message_SequenceOfPrinters::Iterator it(m->Printers()); it.More(); it.Next())
    it.Value()->SetTraceLevel(verbose ? Message_Info : Message_Fail);
}

namespace {

// STEP and IGES share OCCT's XSControl_Reader interface.
template <class Reader>
std::unique_ptr<Shape> read_exchange(rust::Str path, const char *format) {
  std::string p(path);
  require_readable_file(p, format);
  std::lock_guard<std::mutex> guard(static_settings_lock);
  ScopedStaticSetting unit("xstep.cad.unit", "MM");
  Reader reader;
  IFSelect_ReturnStatus st = reader.ReadFile(p.c_str());
  const std::string where = std::string(format) + ": " + p;
  if (st != IFSelect_RetDone) fail(where + ": " + status_name(st));
  if (reader.TransferRoots() == 0) fail(where + ": no root entity could be transferred");
  return non_null(reader.OneShape(), where);
}

}  // namespace

// A crash inside OCCT on a malformed file (seen: truncated IGES) becomes a
// Standard_AccessViolation in these readers, where signals are caught (catch_occt_signals).
std::unique_ptr<Shape> read_step(rust::Str path) {
  OCC_CATCH_SIGNALS
  return read_exchange<STEPControl_Reader>(path, "STEP");
}

std::unique_ptr<Shape> read_iges(rust::Str path) {
  OCC_CATCH_SIGNALS
  return read_exchange<IGESControl_Reader>(path, "IGES");
}

std::unique_ptr<Shape> read_brep(rust::Str path) {
  OCC_CATCH_SIGNALS
  std::string p(path);
  require_readable_file(p, "BREP");
  TopoDS_Shape s;
  BRep_Builder b;
  if (!BRepTools::Read(s, p.c_str(), b)) fail("BREP: " + p + ": not a valid BREP file");
  return non_null(s, "BREP: " + p);
}

std::unique_ptr<Shape> read_brep_string(rust::Str data) {
  OCC_CATCH_SIGNALS
  if (data.size() == 0) fail("BREP string: empty");
  std::istringstream in(std::string(data.data(), data.size()));
  TopoDS_Shape s;
  BRep_Builder b;
  BRepTools::Read(s, in, b);
  if (in.bad()) fail("BREP string: truncated or unreadable");
  return non_null(s, "BREP string");
}

void write_step(const Shape &shape, rust::Str path) {
  std::string p(path);
  if (shape.shape.IsNull()) fail("STEP write: null shape");
  std::lock_guard<std::mutex> guard(static_settings_lock);
  ScopedStaticSetting unit("write.step.unit", "MM");
  STEPControl_Writer writer;
  IFSelect_ReturnStatus st = writer.Transfer(shape.shape, STEPControl_AsIs);
  if (st != IFSelect_RetDone) fail("STEP write: transfer failed: " + status_name(st));
  st = writer.Write(p.c_str());
  if (st != IFSelect_RetDone) fail("STEP write: " + p + ": " + status_name(st));
}

void write_iges(const Shape &shape, rust::Str path) {
  std::string p(path);
  if (shape.shape.IsNull()) fail("IGES write: null shape");
  std::lock_guard<std::mutex> guard(static_settings_lock);
  IGESControl_Writer writer("MM", 1);  // mode 1: B-rep (solids/shells), not just surfaces
  if (!writer.AddShape(shape.shape)) fail("IGES write: shape could not be translated");
  writer.ComputeModel();
  if (!writer.Write(p.c_str())) fail("IGES write: " + p + ": cannot write");
}

void write_brep(const Shape &shape, rust::Str path) {
  std::string p(path);
  if (shape.shape.IsNull()) fail("BREP write: null shape");
  if (!BRepTools::Write(shape.shape, p.c_str())) fail("BREP write: " + p + ": cannot write");
}

rust::String write_brep_string(const Shape &shape) {
  if (shape.shape.IsNull()) fail("BREP write: null shape");
  std::ostringstream out;
  BRepTools::Write(shape.shape, out);
  return rust::String(out.str());
}

ShapeInfo shape_info(const Shape &shape) {
  ShapeInfo info;
  info.is_null = shape.shape.IsNull();
  if (info.is_null) return info;
  static const char *names[] = {"compound", "compsolid", "solid", "shell", "face",
                                "wire",     "edge",      "vertex", "shape"};
  info.shape_type = names[shape.shape.ShapeType()];
  TopTools_IndexedMapOfShape m;
  auto count = [&](TopAbs_ShapeEnum t) {
    m.Clear();
    TopExp::MapShapes(shape.shape, t, m);
    return static_cast<uint32_t>(m.Extent());
  };
  info.solids = count(TopAbs_SOLID);
  info.shells = count(TopAbs_SHELL);
  info.faces = count(TopAbs_FACE);
  info.edges = count(TopAbs_EDGE);
  info.vertices = count(TopAbs_VERTEX);
  return info;
}

namespace {

std::string status_text(BRepCheck_Status s) {
  std::ostringstream o;
  BRepCheck::Print(s, o);
  std::string t = o.str();
  while (!t.empty() && (t.back() == '\n' || t.back() == ' ')) t.pop_back();
  return t;
}

// Problems BRepCheck records for `sub` (in the context of `ctx` too, when given).
void collect_status(const Handle(BRepCheck_Result) &r, const TopoDS_Shape &ctx,
                    std::vector<std::string> &out) {
  if (r.IsNull()) return;
  for (BRepCheck_ListIteratorOfListOfStatus it(r->Status()); it.More(); it.Next())
    if (it.Value() != BRepCheck_NoError) out.push_back(status_text(it.Value()));
  if (!ctx.IsNull()) {
    r->InitContextIterator();
    for (; r->MoreShapeInContext(); r->NextShapeInContext()) {
      if (!r->ContextualShape().IsSame(ctx)) continue;
      for (BRepCheck_ListIteratorOfListOfStatus it(r->StatusOnShape()); it.More(); it.Next())
        if (it.Value() != BRepCheck_NoError) out.push_back(status_text(it.Value()));
    }
  }
}

}  // namespace

CheckReport check_shape(const Shape &shape) {
  CheckReport rep;
  if (shape.shape.IsNull()) fail("check: null shape");
  BRepCheck_Analyzer ana(shape.shape);
  rep.valid = ana.IsValid();
  TopTools_IndexedMapOfShape faces;
  TopExp::MapShapes(shape.shape, TopAbs_FACE, faces);
  for (int i = 1; i <= faces.Extent(); ++i) {
    const TopoDS_Face &f = TopoDS::Face(faces(i));
    std::vector<std::string> problems;
    collect_status(ana.Result(f), TopoDS_Shape(), problems);
    for (TopExp_Explorer w(f, TopAbs_WIRE); w.More(); w.Next())
      collect_status(ana.Result(w.Current()), f, problems);
    for (TopExp_Explorer e(f, TopAbs_EDGE); e.More(); e.Next())
      collect_status(ana.Result(e.Current()), f, problems);
    if (problems.empty()) continue;
    rep.invalid_faces.push_back(i - 1);
    std::sort(problems.begin(), problems.end());
    problems.erase(std::unique(problems.begin(), problems.end()), problems.end());
    std::string line = "Face" + std::to_string(i) + ":";
    for (auto &p : problems) line += " " + p + ";";
    rep.messages.push_back(rust::String(line));
  }
  // Free edges: used by one face only, not a seam, not degenerate.
  TopTools_IndexedDataMapOfShapeListOfShape edge_faces;
  TopExp::MapShapesAndUniqueAncestors(shape.shape, TopAbs_EDGE, TopAbs_FACE, edge_faces);
  for (int i = 1; i <= edge_faces.Extent(); ++i) {
    const TopoDS_Edge &e = TopoDS::Edge(edge_faces.FindKey(i));
    const TopTools_ListOfShape &fl = edge_faces(i);
    if (BRep_Tool::Degenerated(e) || fl.Extent() != 1) continue;
    if (BRep_Tool::IsClosed(e, TopoDS::Face(fl.First()))) continue;
    rep.free_edges++;
  }
  for (TopExp_Explorer s(shape.shape, TopAbs_SOLID); s.More(); s.Next()) {
    rep.solids++;
    bool closed = true;
    for (TopExp_Explorer sh(s.Current(), TopAbs_SHELL); sh.More(); sh.Next())
      closed = closed && BRep_Tool::IsClosed(sh.Current());
    if (closed) rep.closed_solids++;
  }
  return rep;
}

std::unique_ptr<Shape> occt_nurbs_convert(const Shape &shape) {
  OCC_CATCH_SIGNALS
  if (shape.shape.IsNull()) fail("NurbsConvert: null shape");
  BRepBuilderAPI_NurbsConvert conv(shape.shape, Standard_True);
  if (!conv.IsDone()) fail("BRepBuilderAPI_NurbsConvert: not done");
  return std::make_unique<Shape>(conv.Shape());
}

TopoDS_Face face_at(const TopoDS_Shape &shape, uint32_t index, TopTools_IndexedMapOfShape &faces) {
  if (faces.IsEmpty()) TopExp::MapShapes(shape, TopAbs_FACE, faces);
  if (index >= static_cast<uint32_t>(faces.Extent()))
    fail("face index " + std::to_string(index) + " out of range: the shape has " +
         std::to_string(faces.Extent()) + " faces");
  return TopoDS::Face(faces(static_cast<int>(index) + 1));
}

}  // namespace asbuilt
