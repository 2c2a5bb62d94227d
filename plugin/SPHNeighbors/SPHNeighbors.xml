<ServerManagerConfiguration>
  <ProxyGroup name="filters">
    <!-- ================================================================== -->
    <SourceProxy name="SPHNeighbors"
                 class="vtkSPHNeighbors"
                 label="SPH Neighbors">
      <Documentation
        short_help="Neighbour count and neighbour-pair lines of SPH particles within a radius."
        long_help="Finds, for every particle, the other particles within a fixed radius (|xi - xj| &lt;= r, exact in double precision) with the sphnb library.">
        SPH Neighbors searches all points of its inputs (point sets, or all
        point-set blocks of multiblock data sets together) for the pairs of
        particles closer than or at the search radius. Point Sets divides
        them into sets (one per block, or per value of an integer array such
        as DualSPHysics' Type) and Active Pairs chooses which combinations
        are searched (by default all but boundary -> boundary when the data
        says which particles are boundary); Mask Array takes particles out. The output has the
        input points in their order, every input point and field array, the
        point array NeighborCount (colouring by it marks free surfaces,
        splashes and kernel deficiency), one vertex per particle and, with
        Generate Lines, one line per neighbour pair. Radius 0 chooses the
        radius from the data: Support Factor times the largest smoothing
        length when the input has a smoothing-length array (h, hsml, FLUID_h,
        SmoothingLength, ...), else twice the median nearest-neighbour
        distance; the choice is written to the log (Tools, Log Viewer; the
        terminal for pvbatch) and to the field
        data (SPHNeighborsRadius, SPHNeighborsRadiusSource), together with the
        backend that ran and the search time. The Points representation shows
        the particles; Surface or Wireframe shows the pair lines too. On
        several ranks (pvserver or pvbatch under MPI) each rank also searches
        the particles of the other ranks within the radius, so the counts and
        pairs are the serial ones; the halo points a rank's lines use and the
        second copy of a pair found on two ranks are flagged in vtkGhostType.
      </Documentation>

      <InputProperty name="Input"
                     command="AddInputConnection"
                     clean_command="RemoveAllInputs"
                     multiple_input="1">
        <ProxyGroupDomain name="groups">
          <Group name="sources"/>
          <Group name="filters"/>
        </ProxyGroupDomain>
        <DataTypeDomain name="input_type">
          <DataType value="vtkPointSet"/>
          <DataType value="vtkCompositeDataSet"/>
        </DataTypeDomain>
        <InputArrayDomain name="input_array"
                          attribute_type="point"
                          number_of_components="1"
                          optional="1"/>
        <Documentation>
          The particles: one or several point sets (polydata, unstructured
          grid, the output of Table To Points) or multiblock data sets of
          point sets (e.g. DualSPHysics PartFluid and PartBound grouped with
          Group Datasets). Their points are appended in input order.
        </Documentation>
      </InputProperty>

      <DoubleVectorProperty name="Radius"
                            command="SetRadius"
                            number_of_elements="1"
                            default_values="0">
        <DoubleRangeDomain name="range" min="0"/>
        <Documentation>
          Search radius r: particles i and j are neighbours when their distance
          is at most r. 0 chooses the radius from the data (Support Factor x
          max smoothing length, else 2 x typical particle spacing).
        </Documentation>
      </DoubleVectorProperty>

      <IntVectorProperty name="GenerateLines"
                         command="SetGenerateLines"
                         number_of_elements="1"
                         default_values="1">
        <BooleanDomain name="bool"/>
        <Documentation>
          Make one line cell per unordered neighbour pair. Off computes the
          neighbour counts only and never stores the pairs (much less memory).
        </Documentation>
      </IntVectorProperty>

      <IntVectorProperty name="Backend"
                         command="SetBackend"
                         number_of_elements="1"
                         default_values="0">
        <EnumerationDomain name="enum">
          <Entry value="0" text="Auto"/>
          <Entry value="1" text="CPU"/>
          <Entry value="2" text="GLSL"/>
        </EnumerationDomain>
        <Documentation>
          Search backend. Auto picks the fastest available one; CPU is the
          threaded uniform-grid search; GLSL runs fragment-shader passes on the
          GPU through headless EGL (only when the library was built with it).
          The backend that ran is in the field data (SPHNeighborsBackend).
        </Documentation>
      </IntVectorProperty>

      <IntVectorProperty name="PointSets"
                         command="SetPointSets"
                         number_of_elements="1"
                         default_values="0">
        <EnumerationDomain name="enum">
          <Entry value="0" text="All as one set"/>
          <Entry value="1" text="One set per block"/>
          <Entry value="2" text="Set id array"/>
        </EnumerationDomain>
        <Documentation>
          How the particles are divided into point sets. All as one set
          finds every pair within the radius. One set per block makes each
          block of a multiblock (or each input) a set, with the ids 0, 1, ...
          in input order. Set id array makes each value of the integer point
          array Set Id Array (e.g. DualSPHysics' Type or Mk) a set whose id
          is that value. Active Pairs then says which combinations of sets
          are searched; the output gets the point array PointSet.
        </Documentation>
      </IntVectorProperty>

      <StringVectorProperty name="SetIdArray"
                            command="SetSetIdArray"
                            number_of_elements="1"
                            default_values="Auto">
        <ArrayListDomain name="array_list"
                         input_domain_name="input_array"
                         none_string="Auto">
          <RequiredProperties>
            <Property name="Input" function="Input"/>
          </RequiredProperties>
        </ArrayListDomain>
        <Hints>
          <PropertyWidgetDecorator type="GenericDecorator"
                                   mode="visibility"
                                   property="PointSets"
                                   value="2"/>
        </Hints>
        <Documentation>
          Integer point array whose values are the set ids, used when Point
          Sets is Set id array (at most 32 distinct values; an array with
          non-integer values is refused with a message). Auto takes the first one named Type,
          ParticleType, Mk or PointSet (any case).
        </Documentation>
      </StringVectorProperty>

      <StringVectorProperty name="ActivePairs"
                            command="SetActivePairs"
                            number_of_elements="1"
                            default_values="Auto">
        <Documentation>
          Which (query set, candidate set) combinations are searched: query
          particles find neighbours among the candidate set. Auto searches
          every combination except boundary -> boundary when the data says
          which sets are boundary (a block named like *bound*, any case, or
          DualSPHysics' Type 0 or 1 on all its particles) and at least one
          set is not; All searches every combination; otherwise a list of
          set ids such as "0:0, 0:1, 1:0" (fluid-fluid, fluid-boundary,
          boundary-fluid), * standing for every set. The sets and the
          combinations searched are written to the log (a warning only for
          ids that match no set) and the field data (SPHNeighborsActivePairs). NeighborCount counts the
          neighbours in the sets a particle is active against; the lines are
          the pairs active in at least one direction.
        </Documentation>
      </StringVectorProperty>

      <StringVectorProperty name="MaskArray"
                            command="SetMaskArray"
                            number_of_elements="1"
                            default_values="None"
                            panel_visibility="advanced">
        <ArrayListDomain name="array_list"
                         input_domain_name="input_array"
                         none_string="None">
          <RequiredProperties>
            <Property name="Input" function="Input"/>
          </RequiredProperties>
        </ArrayListDomain>
        <Documentation>
          Point array taking particles out of the search: where it is 0 a
          particle is neither a query (NeighborCount 0) nor anybody's
          neighbour; non-zero is active. None: every particle is active.
        </Documentation>
      </StringVectorProperty>

      <StringVectorProperty name="SmoothingLengthArray"
                            command="SetSmoothingLengthArray"
                            number_of_elements="1"
                            default_values="None"
                            panel_visibility="advanced">
        <ArrayListDomain name="array_list"
                         input_domain_name="input_array"
                         none_string="None">
          <RequiredProperties>
            <Property name="Input" function="Input"/>
          </RequiredProperties>
        </ArrayListDomain>
        <Documentation>
          Point array with the smoothing length h, used when Radius is 0
          (radius = Support Factor x max h). None looks for the usual names:
          h, H, hsml, FLUID_h, SmoothingLength, smoothing_length, ...
        </Documentation>
      </StringVectorProperty>

      <DoubleVectorProperty name="SupportFactor"
                            command="SetSupportFactor"
                            number_of_elements="1"
                            default_values="2"
                            panel_visibility="advanced">
        <DoubleRangeDomain name="range" min="0.000001" max="1000000"/>
        <Documentation>
          Kernel support in units of h: radius = Support Factor x max h when
          Radius is 0 and a smoothing-length array exists (2 for the cubic
          spline and Wendland kernels' 2h support).
        </Documentation>
      </DoubleVectorProperty>

      <IntVectorProperty name="NeighborDefinition"
                         command="SetNeighborDefinition"
                         number_of_elements="1"
                         default_values="0">
        <EnumerationDomain name="enum">
          <Entry value="0" text="Fixed radius"/>
          <Entry value="1" text="Gather"/>
          <Entry value="2" text="Scatter"/>
          <Entry value="3" text="Symmetric"/>
          <Entry value="4" text="Mean"/>
        </EnumerationDomain>
        <Documentation>
          Which particles are neighbours. Fixed radius (the default): within
          Radius of each other. With per-particle smoothing lengths h (the
          Smoothing Length Array) and kernel radii R = Support Factor x h:
          Gather, j within R_i (the particles in i's kernel: SPH density);
          Scatter, i within R_j; Symmetric, either (SWIFT, Gadget-2, Phantom
          force loops); Mean, within (R_i + R_j) / 2 (Monaghan). Decided
          exactly in double. Lines are the pairs related in either direction,
          with the cell array NeighborDirection (1: j in i's kernel, 2: i in
          j's, 3: both).
        </Documentation>
      </IntVectorProperty>

      <IntVectorProperty name="StrictInequality"
                         command="SetStrictInequality"
                         number_of_elements="1"
                         default_values="0"
                         panel_visibility="advanced">
        <BooleanDomain name="bool"/>
        <Documentation>
          Neighbours strictly closer than the radius (d &lt; r, d &lt; R),
          as SWIFT, Gadget-2, Phantom and pysph test, instead of d &lt;= r.
        </Documentation>
      </IntVectorProperty>

      <IntVectorProperty name="PeriodicAxes"
                         command="SetPeriodicAxes"
                         number_of_elements="3"
                         default_values="0 0 0">
        <IntRangeDomain name="range" min="0 0 0" max="1 1 1"/>
        <Documentation>
          Periodic axes x y z (1 = periodic): pairs across the faces of the
          Periodic Box count (the nearest image, exact), and such a pair is
          drawn to an image point of its second particle appended after the
          input's points (vtkGhostType DUPLICATEPOINT, ImageOf naming the
          particle), so that no line crosses the box. Requires 2 r &lt;= the
          box length on those axes. On several ranks the halo reaches across
          the faces too: the serial answer.
        </Documentation>
      </IntVectorProperty>

      <DoubleVectorProperty name="PeriodicBox"
                            command="SetPeriodicBox"
                            number_of_elements="6"
                            default_values="0 0 0 0 0 0">
        <Documentation>
          The periodic box: xmin xmax ymin ymax zmin zmax (only the periodic
          axes' values are used). All 0, the default, takes the input's
          bounds (on several ranks, of all ranks' points); a run's box is rarely its particles' bounds, so type it.
          Particles must lie inside it on the periodic axes.
        </Documentation>
      </DoubleVectorProperty>

      <IntVectorProperty name="GenerateVertices"
                         command="SetGenerateVertices"
                         number_of_elements="1"
                         default_values="1"
                         panel_visibility="advanced">
        <BooleanDomain name="bool"/>
        <Documentation>
          Make one vertex cell per particle so that every particle is drawn.
        </Documentation>
      </IntVectorProperty>

      <IntVectorProperty name="NumberOfThreads"
                         command="SetNumberOfThreads"
                         number_of_elements="1"
                         default_values="0"
                         panel_visibility="advanced">
        <IntRangeDomain name="range" min="0" max="4096"/>
        <Documentation>
          Worker threads of the CPU search; 0 uses one per processor. The
          result does not depend on it.
        </Documentation>
      </IntVectorProperty>

      <IntVectorProperty name="SpacingSampleSize"
                         command="SetSpacingSampleSize"
                         number_of_elements="1"
                         default_values="2000"
                         panel_visibility="advanced">
        <IntRangeDomain name="range" min="1"/>
        <Documentation>
          Particles sampled to measure the typical spacing (median nearest-
          neighbour distance) when Radius is 0 and no smoothing length exists.
        </Documentation>
      </IntVectorProperty>

      <PropertyGroup label="Search">
        <Property name="Radius"/>
        <Property name="SmoothingLengthArray"/>
        <Property name="SupportFactor"/>
        <Property name="NeighborDefinition"/>
        <Property name="StrictInequality"/>
        <Property name="SpacingSampleSize"/>
        <Property name="Backend"/>
        <Property name="NumberOfThreads"/>
      </PropertyGroup>
      <PropertyGroup label="Point sets">
        <Property name="PointSets"/>
        <Property name="SetIdArray"/>
        <Property name="ActivePairs"/>
        <Property name="MaskArray"/>
      </PropertyGroup>
      <PropertyGroup label="Periodic box">
        <Property name="PeriodicAxes"/>
        <Property name="PeriodicBox"/>
      </PropertyGroup>
      <PropertyGroup label="Output">
        <Property name="GenerateLines"/>
        <Property name="GenerateVertices"/>
      </PropertyGroup>

      <Hints>
        <ShowInMenu category="SPH"/>
        <RepresentationType view="RenderView" type="Points"/>
      </Hints>
    </SourceProxy>
  </ProxyGroup>
</ServerManagerConfiguration>
