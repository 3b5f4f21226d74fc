<?xml version="1.0"?>
<package format="2">
  <name>shoulder_drake</name>
  <version>0.1.0</version>
  <description>Glenohumeral joint model of shoulder_drake: scapula, humerus, their meshes and the hydroelastic joint contact.</description>
  <maintainer email="shoulder-drake@users.noreply.invalid">shoulder_drake developers</maintainer>
  <license>Apache-2.0 (meshes, see meshes/README.md); model files: same as the package</license>
</package>
