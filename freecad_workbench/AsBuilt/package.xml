<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<!-- Addon Manager metadata (https://wiki.freecad.org/Package_Metadata). The workbench needs its
     native module, built by freecad_workbench/install.sh (Rust + the system OpenCASCADE). -->
<package format="1" xmlns="https://wiki.freecad.org/Package_Metadata">
  <name>AsBuilt</name>
  <description>Scan to CAD: import point clouds in full precision, clean them, join stations,
    register them to the design, colour deviation maps with tolerance and pass criterion, HTML
    reports, sections, and exact as-built NURBS models that follow the design's topology.</description>
  <version>0.1.0</version>
  <date>2026-12-21</date>
  <maintainer email="maintainers@users.noreply.asbuilt.example">AsBuilt maintainers</maintainer>
  <license>LGPL-2.1-or-later</license>
  <icon>Resources/icons/AsBuilt.svg</icon>
  <tag>scan</tag>
  <tag>point cloud</tag>
  <tag>inspection</tag>
  <tag>reverse engineering</tag>
  <content>
    <workbench>
      <name>AsBuilt</name>
      <classname>AsBuiltWorkbench</classname>
      <subdirectory>./</subdirectory>
      <icon>Resources/icons/AsBuilt.svg</icon>
      <freecadmin>0.20.0</freecadmin>
      <depend>Points</depend>
      <depend>Part</depend>
    </workbench>
  </content>
</package>
