function failures = run_tests()
%RUN_TESTS The MATLAB/Octave front end's tests, against the lpvsid binary
%   ($LPVSID_BIN): each test prints "ok" or "FAILED" with the reason, and
%   the count of failures is returned (.ci/run exits with it).
tests = {@identify_equals_the_command_line, @several_experiments_equal_the_command_line, ...
  @validate_gives_the_command_lines_vaf, @simulate_equals_the_command_line, ...
  @a_toolbox_layout_struct_validates_the_same, @errors_are_one_line, ...
  @montecarlo_equals_the_command_line, @to_idafflpv_expands_constant_matrices, ...
  @help_texts_name_every_flag};
failures = 0;
for i = 1:numel(tests)
  name = func2str(tests{i});
  try
    tests{i}();
    fprintf('ok      %s\n', name);
  catch e
    failures = failures + 1;
    fprintf('FAILED  %s: %s\n', name, e.message);
  end
end
fprintf('%d of %d MATLAB/Octave tests passed\n', numel(tests) - failures, numel(tests));
end

% ---------------------------------------------------------------- helpers

function out = cli(varargin)
% The binary with these arguments; its standard output. Fails on an error.
cmd = quote(getenv('LPVSID_BIN'));
for i = 1:numel(varargin)
  a = varargin{i};
  if isnumeric(a), a = sprintf('%.17g', a); end
  cmd = [cmd ' ' quote(a)]; %#ok<AGROW>
end
[status, out] = system([cmd ' 2>&1']);
check(status == 0, sprintf('%s failed: %s', cmd, out));
end

function q = quote(s)
q = ['''' strrep(s, '''', '''\''''') ''''];
end

function check(ok, why)
if ~ok
  error('check:failed', '%s', why);
end
end

function dir = data_dir(varargin)
% A directory with `lpvsid generate`'s train.csv, validation.csv (and the
% true model), removed when Octave exits.
persistent made
key = strjoin(cellfun(@num2str, varargin, 'UniformOutput', false), ' ');
if isempty(made), made = struct('key', {}, 'dir', {}); end
for i = 1:numel(made)
  if strcmp(made(i).key, key), dir = made(i).dir; return; end
end
dir = tempname();
mkdir(dir);
cli('generate', varargin{:}, '--out', dir);
made(end + 1) = struct('key', key, 'dir', dir);
end

function [u, y, mu] = read_csv(file)
% A data CSV's u*, y*, mu* columns, samples x channels.
fid = fopen(file);
header = strsplit(strtrim(fgetl(fid)), ',');
fclose(fid);
values = dlmread(file, ',', 1, 0);
pick = @(p) values(:, ~cellfun(@isempty, regexp(header, ['^' p '\d+$'])));
u = pick('u'); y = pick('y'); mu = pick('mu');
end

function m = cli_model(json, dir)
% The command line's model file as the toolbox's matrices (export --to mat).
mat = fullfile(dir, 'cli-model.mat');
cli('export', '--model', json, '--to', 'mat', '--out', mat);
m = load(mat);
end

function same_matrices(model, want, tol)
for name = {'A', 'B', 'C', 'D', 'K'}
  a = model.(name{1}); b = want.(name{1});
  check(isequal(size(a), size(b)), sprintf('%s is %dx%d, the CLI''s %dx%d', name{1}, size(a, 1), size(a, 2), size(b, 1), size(b, 2)));
  err = max(abs(a(:) - b(:)));
  check(err <= tol, sprintf('%s differs from the CLI''s by %g (> %g)', name{1}, err, tol));
end
end

% ------------------------------------------------------------------ tests

function identify_equals_the_command_line()
% The issue's call on generated section 4.8.1 data: the same model as
% `lpvsid identify` with the same options. Both are the same binary's
% doubles passed through MAT-files, so 1e-12 is a wide margin (0 is seen).
dir = data_dir('--case', 'verdult', '--samples', 1000, '--snr', 40, '--seed', 3);
[u, y, mu] = read_csv(fullfile(dir, 'train.csv'));
model = lpvsid_identify(u, y, mu, 'method', 'lpv-pbsid-opt', 'past', 3, 'future', 3, 'order', 4, 'reg', 'tikhonov:gcv');
json = fullfile(dir, 'm.json');
cli('identify', '--data', fullfile(dir, 'train.csv'), '--method', 'lpv-pbsid-opt', '--past', 3, '--future', 3, ...
  '--order', 4, '--reg', 'tikhonov:gcv', '--out', json);
want = cli_model(json, dir);
same_matrices(model, want, 1e-12);
check(model.m == 4 && model.r == 2 && size(model.A, 1) == 4, 'm, r or n is wrong');
check(strcmp(model.provenance.name, 'lpv-pbsid-opt') && model.provenance.past == 3, 'the provenance names another method');
check(strcmp(model.provenance.regularisation, 'tikhonov:gcv'), 'the provenance lost the regularisation');
check(numel(model.singular_values) == 9, 'the singular values are not f*l = 9');
% Options by underscores and switches: the same as their flags.
a = lpvsid_identify(u, y, mu, 'past', 2, 'future', 2, 'order', 4, 'no_feedthrough', true, 'scale', false);
cli('identify', '--data', fullfile(dir, 'train.csv'), '--method', 'lpv-pbsid-opt', '--past', 2, '--future', 2, ...
  '--order', 4, '--no-feedthrough', '--out', json);
same_matrices(a, cli_model(json, dir), 1e-12);
check(all(a.D(:) == 0), 'no-feedthrough gave a D that is not zero');
end

function several_experiments_equal_the_command_line()
% Cell arrays of records: the command line's repeated --data.
dir = data_dir('--case', 'verdult', '--samples', 1000, '--snr', 40, '--seed', 4);
[u, y, mu] = read_csv(fullfile(dir, 'train.csv'));
cuts = {1:300, 351:650, 701:1000};
U = cellfun(@(k) u(k, :), cuts, 'UniformOutput', false);
Y = cellfun(@(k) y(k, :), cuts, 'UniformOutput', false);
M = cellfun(@(k) mu(k, :), cuts, 'UniformOutput', false);
model = lpvsid_identify(U, Y, M, 'past', 3, 'future', 3, 'order', 4, 'reg', 'tikhonov:gcv');
args = {};
for k = 1:3
  file = fullfile(dir, sprintf('part%d.csv', k));
  fid = fopen(file, 'w');
  fprintf(fid, 'u1,u2,y1,y2,y3,mu1,mu2,mu3,mu4\n');
  fprintf(fid, [strjoin(repmat({'%.17g'}, 1, 9), ',') '\n'], [U{k}, Y{k}, M{k}]');
  fclose(fid);
  args = [args, {'--data', file}]; %#ok<AGROW>
end
json = fullfile(dir, 'parts.json');
cli('identify', args{:}, '--method', 'lpv-pbsid-opt', '--past', 3, '--future', 3, '--order', 4, '--reg', 'tikhonov:gcv', '--out', json);
same_matrices(model, cli_model(json, dir), 1e-12);
end

function validate_gives_the_command_lines_vaf()
% lpvsid_validate on the validation record: the VAF `lpvsid validate
% --json` prints for the CLI's model. The same doubles; 1e-12 covers the
% JSON text's last-digit rounding in jsondecode.
dir = data_dir('--case', 'verdult', '--samples', 1000, '--snr', 40, '--seed', 3);
[u, y, mu] = read_csv(fullfile(dir, 'train.csv'));
[uv, yv, muv] = read_csv(fullfile(dir, 'validation.csv'));
model = lpvsid_identify(u, y, mu, 'method', 'lpv-pbsid-opt', 'past', 3, 'future', 3, 'order', 4, 'reg', 'tikhonov:gcv');
[vaf, report] = lpvsid_validate(model, uv, yv, muv);
json = fullfile(dir, 'v.json');
cli('identify', '--data', fullfile(dir, 'train.csv'), '--method', 'lpv-pbsid-opt', '--past', 3, '--future', 3, ...
  '--order', 4, '--reg', 'tikhonov:gcv', '--out', json);
want = jsondecode(cli('validate', '--model', json, '--data', fullfile(dir, 'validation.csv'), '--json'));
check(numel(vaf) == 3 && max(abs(vaf - want.vaf(:)')) <= 1e-12, sprintf('VAF %s against the CLI''s %s', mat2str(vaf, 17), mat2str(want.vaf(:)', 17)));
check(report.meaningful, 'the report says the VAF is not meaningful');
check(all(vaf > 99), 'section 4.8.1 validates above 99 % (the thesis''s figure)');
% The estimated initial state, as --x0 estimate.
e = lpvsid_validate(model, uv(301:end, :), yv(301:end, :), muv(301:end, :), 'x0', 'estimate');
z = lpvsid_validate(model, uv(301:end, :), yv(301:end, :), muv(301:end, :));
check(all(e >= z), 'the estimated initial state scores below x0 = 0 on a record cut mid-run');
end

function simulate_equals_the_command_line()
% lpvsid_simulate: the outputs `lpvsid simulate` writes for the same model
% (its CSV's shortest round-trip decimals read back exactly: 1e-12 is
% margin), and the VAF computed from them here is lpvsid_validate's to
% 1e-9 (the same formula, summed in another order).
dir = data_dir('--case', 'verdult', '--samples', 1000, '--snr', 40, '--seed', 3);
[u, y, mu] = read_csv(fullfile(dir, 'train.csv'));
[uv, yv, muv] = read_csv(fullfile(dir, 'validation.csv'));
model = lpvsid_identify(u, y, mu, 'past', 3, 'future', 3, 'order', 4);
yhat = lpvsid_simulate(model, uv, muv);
check(isequal(size(yhat), size(yv)), 'the simulated outputs are not samples x l');
json = fullfile(dir, 's.json');
cli('identify', '--data', fullfile(dir, 'train.csv'), '--method', 'lpv-pbsid-opt', '--past', 3, '--future', 3, '--order', 4, '--out', json);
out = fullfile(dir, 'yhat.csv');
cli('simulate', '--model', json, '--data', fullfile(dir, 'validation.csv'), '--out', out);
want = dlmread(out, ',', 1, 0);
check(max(abs(yhat(:) - want(:))) <= 1e-12, 'the simulation differs from the CLI''s');
mine = max(1 - var(yv - yhat) ./ var(yv), 0) * 100;
check(max(abs(mine - lpvsid_validate(model, uv, yv, muv))) <= 1e-9, 'the VAF of the simulation is not validate''s');
end

function a_toolbox_layout_struct_validates_the_same()
% A struct with only the toolbox's A, B, C, D, K and m, every matrix as m
% blocks (a constant one as [X 0 ... 0], the same map as mu1 = 1): the
% binary reads it and scores it as the model it came from. The zeros add
% nothing, so the VAF is the same to rounding (1e-10).
dir = data_dir('--case', 'verdult', '--samples', 1000, '--snr', 40, '--seed', 3);
[u, y, mu] = read_csv(fullfile(dir, 'train.csv'));
[uv, yv, muv] = read_csv(fullfile(dir, 'validation.csv'));
model = lpvsid_identify(u, y, mu, 'past', 3, 'future', 3, 'order', 4);
n = size(model.A, 1); m = model.m;
wide = @(X, w) [X, zeros(size(X, 1), w * m - size(X, 2))];
plain = struct('A', model.A, 'B', wide(model.B, 2), 'C', wide(model.C, n), 'D', wide(model.D, 2), 'K', wide(model.K, 3), 'm', m);
check(size(plain.B, 2) == 2 * m && size(plain.C, 2) == n * m, 'the test did not widen B and C');
got = lpvsid_validate(plain, uv, yv, muv);
want = lpvsid_validate(model, uv, yv, muv);
check(max(abs(got - want)) <= 1e-10, sprintf('the toolbox-layout struct scores %s against %s', mat2str(got, 12), mat2str(want, 12)));
% A model edited here is the model the binary scores.
worse = model;
worse.C = 2 * model.C;
check(all(lpvsid_validate(worse, uv, yv, muv) < want), 'doubling C did not lower the VAF');
end

function errors_are_one_line()
% The binary's one-line messages as MATLAB errors (identifier lpvsid:cli).
dir = data_dir('--case', 'verdult', '--samples', 1000, '--snr', 40, '--seed', 3);
[u, y, mu] = read_csv(fullfile(dir, 'train.csv'));
expect_error(@() lpvsid_identify(u, y, mu, 'colour', 'red'), 'lpvsid:cli', 'unexpected argument ''--colour''');
expect_error(@() lpvsid_identify(u, y, mu, 'method', 'moesp'), 'lpvsid:cli', 'invalid value ''moesp'' for ''--method');
expect_error(@() lpvsid_identify(u, y, mu, 'past', 0), 'lpvsid:cli', 'past');
bad = y;
bad(18, 2) = NaN;
expect_error(@() lpvsid_identify(u, bad, mu), 'lpvsid:cli', 'y2');
expect_error(@() lpvsid_identify(u(1:10, :), y, mu), 'lpvsid:data', 'u has 10 samples');
expect_error(@() lpvsid_identify(u, y, mu, 'order'), 'lpvsid:options', 'name-value pairs');
expect_error(@() lpvsid_identify(u, y, mu, 'data', 'x.csv'), 'lpvsid:options', 'set by lpvsid_identify');
expect_error(@() lpvsid_validate(struct('A', 1), u, y, mu), 'lpvsid:model', 'no field B');
expect_error(@() lpvsid_montecarlo('nope', 2), 'lpvsid:cli', 'unknown case ''nope''');
old = getenv('LPVSID_BIN');
setenv('LPVSID_BIN', '/nonexistent/lpvsid');
try
  expect_error(@() lpvsid_identify(u, y, mu), 'lpvsid:binary', 'not a file');
catch e
  setenv('LPVSID_BIN', old);
  rethrow(e);
end
setenv('LPVSID_BIN', old);
end

function expect_error(f, id, needle)
try
  f();
catch e
  check(strcmp(e.identifier, id), sprintf('error %s (%s), expected %s', e.identifier, e.message, id));
  check(~isempty(strfind(e.message, needle)), sprintf('message "%s" lacks "%s"', e.message, needle));
  check(isempty(strfind(e.message, sprintf('\n'))), sprintf('message "%s" is not one line', e.message));
  return
end
error('check:failed', 'no error; expected %s with "%s"', id, needle);
end

function montecarlo_equals_the_command_line()
% The records of `lpvsid montecarlo` with the same seed, run for run.
dir = tempname();
mkdir(dir);
file = fullfile(dir, 'r.jsonl');
cli('montecarlo', '--case', 'verdult', '--runs', 5, '--seed', 7, '--samples', 500, '--out', file);
lines = regexp(fileread(file), '\n', 'split');
lines = lines(~cellfun(@isempty, lines));
[records, summary] = lpvsid_montecarlo('verdult', 5, 'seed', 7, 'samples', 500);
check(numel(records) == 5, sprintf('%d records, expected 5', numel(records)));
for k = 1:5
  want = jsondecode(lines{k});
  check(records{k}.run_id == want.run_id && isequal(records{k}.vaf, want.vaf), sprintf('run %d differs', k - 1));
  check(isequal(records{k}.eigenvalues, want.eigenvalues), sprintf('run %d''s eigenvalues differ', k - 1));
end
check(summary.runs == 5 && numel(summary.mean) == 3, 'the summary is not of 5 runs and 3 outputs');
shard = lpvsid_montecarlo('verdult', 5, 'seed', 7, 'samples', 500, 'shard', '1/2');
check(numel(shard) == 2 && shard{1}.run_id == 1 && isequal(shard{2}.vaf, records{4}.vaf), 'shard 1/2 is not runs 1 and 3');
end

function to_idafflpv_expands_constant_matrices()
% Without the toolbox: a clear error. With a stand-in idafflpv on the path
% (a test double that returns its arguments; the toolbox is not needed to
% check what is handed to it): every matrix as m blocks, x0 = 0, Ts = -1.
dir = data_dir('--case', 'verdult', '--samples', 1000, '--snr', 40, '--seed', 3);
[u, y, mu] = read_csv(fullfile(dir, 'train.csv'));
model = lpvsid_identify(u, y, mu, 'past', 3, 'future', 3, 'order', 4);
if exist('idafflpv') == 0 %#ok<EXIST>
  expect_error(@() lpvsid_to_idafflpv(model), 'lpvsid:toolbox', 'PBSID toolbox');
end
stand_in = tempname();
mkdir(stand_in);
fid = fopen(fullfile(stand_in, 'idafflpv.m'), 'w');
fprintf(fid, 'function s = idafflpv(a, b, c, d, k, x0, Ts)\ns = struct(''a'', a, ''b'', b, ''c'', c, ''d'', d, ''k'', k, ''x0'', x0, ''Ts'', Ts);\nend\n');
fclose(fid);
addpath(stand_in);
cleanup = onCleanup(@() rmpath(stand_in)); %#ok<NASGU>
sys = lpvsid_to_idafflpv(model);
check(isequal(size(sys.a), [4 16]) && isequal(size(sys.b), [4 8]) && isequal(size(sys.c), [3 16]), 'A, B or C is not m blocks');
check(isequal(size(sys.d), [3 8]) && isequal(size(sys.k), [4 12]), 'D or K is not m blocks');
check(isequal(sys.c(:, 1:4), model.C) && all(all(sys.c(:, 5:end) == 0)), 'the constant C is not [C 0 0 0]');
check(isequal(sys.a, model.A) && isequal(sys.x0, zeros(4, 1)) && sys.Ts == -1, 'A, x0 or Ts is wrong');
end

function help_texts_name_every_flag()
% Each function's help documents every flag of its command (but those
% the function sets itself): the option names are the CLI's.
pairs = {'lpvsid_identify', 'identify', {'data', 'inputs', 'outputs', 'scheduling', 'out', 'help'}; ...
  'lpvsid_validate', 'validate', {'model', 'data', 'inputs', 'outputs', 'scheduling', 'json', 'help'}; ...
  'lpvsid_simulate', 'simulate', {'model', 'data', 'inputs', 'outputs', 'scheduling', 'out', 'help'}; ...
  'lpvsid_montecarlo', 'montecarlo', {'case', 'runs', 'help'}};
for i = 1:size(pairs, 1)
  text = help(pairs{i, 1});
  % The options list's flags: lines that start with them.
  flags = regexp(cli(pairs{i, 2}, '--help'), '^\s+(?:-[a-zA-Z], )?--([a-z0-9-]+)', 'tokens', 'lineanchors');
  flags = unique(cellfun(@(t) t{1}, flags, 'UniformOutput', false));
  for f = flags
    if any(strcmp(f{1}, pairs{i, 3})), continue; end
    check(~isempty(strfind(text, ['''' f{1} ''''])), sprintf('%s''s help does not document ''%s''', pairs{i, 1}, f{1}));
  end
end
end
