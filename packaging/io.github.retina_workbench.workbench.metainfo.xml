<?xml version="1.0" encoding="UTF-8"?>
<!-- AppStream metadata of the workbench: software centres and `appstreamcli` read it. -->
<component type="desktop-application">
  <id>io.github.retina_workbench.workbench</id>
  <metadata_license>CC0-1.0</metadata_license>
  <project_license>MIT</project_license>
  <name>RETINA workbench</name>
  <summary>Design, align, calibrate and drive an optical stimulator for space cameras</summary>
  <description>
    <p>
      The RETINA workbench drives an optical hardware-in-the-loop facility: an OLED microdisplay
      seen by a space camera through a relay and a collimator lens system on one rail.
    </p>
    <p>It covers the facility's whole life:</p>
    <ul>
      <li>feasibility maps and lens configuration from commercial lenses, with ray-traced spot
        diagrams</li>
      <li>bench alignment and the guided geometric calibration</li>
      <li>upstream and downstream compensation</li>
      <li>HIL campaigns of star fields, Moon scenes and the real sky</li>
    </ul>
    <p>
      It runs the same on real hardware (Thorlabs APT stages, UVC and GenICam cameras) and on a
      built-in simulated bench.
    </p>
  </description>
  <launchable type="desktop-id">retina-gui.desktop</launchable>
  <icon type="stock">retina-workbench</icon>
  <categories>
    <category>Science</category>
    <category>Physics</category>
  </categories>
  <provides>
    <binary>retina</binary>
    <binary>retina-gui</binary>
  </provides>
  <content_rating type="oars-1.1"/>
  <releases>
    <release version="0.1.0" date="2026-12-20"/>
  </releases>
</component>
